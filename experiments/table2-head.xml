<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, Table 2 (head column) and the head curves of Figures 5-10: 1024x768,
     step 0.25 voxel, 1 to 32 dual-Opteron nodes (2 to 64 processors) with and without LZO
     compression and cross-node occlusion; the speedup's reference is one processor without
     either (simulated once). Our head is the Debian cranium CT resampled to 256^3, not the paper's scan, seen from the
     front (experiments/README.md, "Paper scenes"). -->
<experiment name="table2-head">
  <dataset name="head-ct-256"/>
  <!-- The paper's one described family (experiments/README.md, "Paper scenes"): transparent
       isosurfaces at the Table 2 opacity (15 % per sample), on the head's material boundaries:
       skin (-500 HU), soft tissue (300 HU), bone (1200 HU). -->
  <transfer_function preset="isosurfaces" centres="-500 300 1200" half_width="100"
                     opacity="0.15" unit_length="sample"/>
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
