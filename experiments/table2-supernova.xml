<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, Table 2 (supernova column) and the supernova curves of Figures 5-10: 1024x768,
     step 0.25 voxel, 1 to 32 dual-Opteron nodes (2 to 64 processors) with and without LZO
     compression and cross-node occlusion; the speedup's reference is one processor without
     either (simulated once). Our supernova is the 864^3 procedural stand-in (kernel/data/generators/README.md) with the
     15 % transparent isosurfaces of Figure 11, opacity per sample; which of its two transfer
     functions the paper's Table 2 used is not said (experiments/README.md, "Paper scenes").
     About 4.3 GiB of bricks and 35 s to build them on 2 cores. -->
<experiment name="table2-supernova">
  <dataset generator="supernova" size="864" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="sample"/>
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
    <value processors="64" compression="lzo" occlusion="off" quantity="speedup" value="40"/>
    <value processors="64" compression="none" occlusion="on" quantity="speedup" value="41"/>
    <value processors="64" compression="lzo" occlusion="on" quantity="speedup" value="45"/>
  </paper>
</experiment>
