<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, Table 2 (head column) and the head curves of Figures 5-10: 1024x768,
     step 0.25 voxel, 1 to 32 dual-Opteron nodes (2 to 64 processors) with and without LZO
     compression and cross-node occlusion; the speedup's reference is one processor without
     either (simulated once). Our head is the Debian cranium CT resampled to 256^3, not the paper's scan, seen from the
     front. -->
<experiment name="table2-head">
  <dataset name="head-ct-256"/>
  <!-- Skin and soft tissue as the default scene's tents (0.15 per mm), bone opaque (0.9 per mm
       from 1200 HU): a skull as in the paper's Figure 13, so that occlusion has work to save. -->
  <transfer_function unit_length="1">
    <point value="-600" color="0.9 0.7 0.6" opacity="0"/>
    <point value="-500" color="0.9 0.7 0.6" opacity="0.15"/>
    <point value="-400" color="0.9 0.7 0.6" opacity="0"/>
    <point value="200" color="1 0.9 0.8" opacity="0"/>
    <point value="300" color="1 0.9 0.8" opacity="0.15"/>
    <point value="400" color="1 0.9 0.8" opacity="0"/>
    <point value="700" color="1 1 1" opacity="0"/>
    <point value="1200" color="1 1 1" opacity="0.9"/>
    <point value="3100" color="1 1 1" opacity="0.9"/>
  </transfer_function>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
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
    <value processors="64" compression="lzo" occlusion="off" quantity="speedup" value="9.5"/>
    <value processors="64" compression="none" occlusion="on" quantity="speedup" value="10.5"/>
    <value processors="64" compression="lzo" occlusion="on" quantity="speedup" value="12.3"/>
  </paper>
</experiment>
