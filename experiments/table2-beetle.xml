<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, Table 2 (beetle column) and the beetle curves of Figures 5-10: 1024x768,
     step 0.25 voxel, 1 to 32 dual-Opteron nodes (2 to 64 processors) with and without LZO
     compression and cross-node occlusion; the speedup's reference is one processor without
     either (simulated once). Our beetle is the 512^3 procedural stand-in (kernel/data/generators/README.md), with two
     transparent isosurfaces (soft tissue and cuticle) at the Table 2 opacity, 15 % per sample;
     the paper gives neither transfer function nor view (experiments/README.md, "Paper
     scenes", says what is decided and what `experiments/bands.py` varies). -->
<experiment name="table2-beetle">
  <dataset generator="beetle" size="512" seed="1"/>
  <transfer_function preset="isosurfaces" centres="1200 2400" half_width="300" opacity="0.15"
                     unit_length="sample"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="1024" height="768"/>
  <render step="0.25" step_unit="voxel" brick_size="32"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="../platforms/paper-cluster-32.xml" cores_per_node="2" network="exact"/>
  <occlusion threshold="100"/>
  <sweep>
    <param name="cluster@nodes" values="1 2 4 8 16 32"/>
    <param name="compositing@compression" values="none lzo"/>
    <param name="occlusion@enabled" values="off on"/>
  </sweep>
  <paper source="Table 2">
    <value processors="64" compression="lzo" occlusion="off" quantity="speedup" value="25.5"/>
    <value processors="64" compression="none" occlusion="on" quantity="speedup" value="27.6"/>
    <value processors="64" compression="lzo" occlusion="on" quantity="speedup" value="30"/>
  </paper>
</experiment>
