<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, Figures 11 and 12: the supernova with transparent isosurfaces at 8 % and
     at 15 % opacity, with and without cross-node occlusion (LZO on), 1 to 32 dual-core nodes,
     1024x768, step 0.25 voxel, opacity per sample (experiments/README.md, "Paper scenes"). The 864^3 procedural stand-in (kernel/data/generators/README.md):
     about 4.3 GiB of bricks and 35 s to build them on 2 cores, once: the two transfer functions
     are transparent in the same places, so the 15 % scene renders on the 8 % scene's bricks. The paper gives no numbers here, only claims: 15 % opacity
     is about 30 % faster than 8 % with occlusion, and the occlusion pixels exchanged grow
     irregularly with the node count (Figure 12: occlusion_span_pixels). -->
<experiment name="fig11-supernova">
  <dataset generator="supernova" size="864" seed="1"/>
  <transfer_functions>
    <transfer_function name="tf8" preset="isosurfaces" centres="0.5 0.8 1.1 1.4"
                       half_width="0.06" opacity="0.08" unit_length="sample"/>
    <transfer_function name="tf15" preset="isosurfaces" centres="0.5 0.8 1.1 1.4"
                       half_width="0.06" opacity="0.15" unit_length="sample"/>
  </transfer_functions>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="1024" height="768"/>
  <render step="0.25" step_unit="voxel" brick_size="32"/>
  <cluster platform="../platforms/paper-cluster-32.xml" cores_per_node="2"/>
  <compositing compression="lzo"/>
  <occlusion threshold="100"/>
  <sweep>
    <param name="transfer_function" values="tf8 tf15"/>
    <param name="occlusion@enabled" values="off on"/>
    <param name="cluster@nodes" values="1 2 4 8 16 32"/>
  </sweep>
</experiment>
