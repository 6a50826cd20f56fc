<?xml version="1.0"?>
<!-- The paper's future work side by side: the base configuration of experiments/future_work.py,
     which runs it (and the head and beetle of table2-*.xml) with each idea alone and combined:
     occluder-first scheduling (occlusion@schedule), hierarchical span propagation
     (occlusion@propagation="tree"), occlusion-driven level of detail (render@lod), on the
     paper's GigE cluster and on 10 GbE (experiments/README.md, "The paper's future work, side
     by side"). The supernova stand-in at 256^3 with transparent isosurfaces at 8 % and 15 %
     opacity per sample (as fig11-supernova.xml), 256x192, step 0.25 voxel, cross-node occlusion
     without compression; the paper's cluster extended to 1024 nodes. Run alone, it is the
     baseline of every variant (visibility order, direct spans, no level of detail). -->
<experiment name="future-work">
  <dataset generator="supernova" size="256" seed="1"/>
  <transfer_functions>
    <transfer_function name="tf8" preset="isosurfaces" centres="0.5 0.8 1.1 1.4"
                       half_width="0.06" opacity="0.08" unit_length="sample"/>
    <transfer_function name="tf15" preset="isosurfaces" centres="0.5 0.8 1.1 1.4"
                       half_width="0.06" opacity="0.15" unit_length="sample"/>
  </transfer_functions>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="256" height="192"/>
  <!-- Bricks of 16 voxels (16^3 of them), not 32 (8^3 = 512): 1024 nodes need a brick each. -->
  <render step="0.25" step_unit="voxel" brick_size="16"/>
  <cluster platform="../platforms/paper-cluster-1024.xml" cores_per_node="2"/>
  <compositing compression="none"/>
  <occlusion enabled="on" threshold="100"/>
  <sweep>
    <param name="cluster@nodes" values="2 8 64 1024"/>
    <param name="transfer_function" values="tf8 tf15"/>
  </sweep>
</experiment>
