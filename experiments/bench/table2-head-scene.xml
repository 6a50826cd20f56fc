<?xml version="1.0"?>
<!-- The scene of experiments/table2-head.xml as a <scene> for `sortlast render`: the head CT at
     256^3 with the paper's transparent isosurfaces (15 % per sample) at skin, soft tissue and
     bone, step 0.25 voxel, seen from the front at 1024x768. Used to time the kernel on a paper
     scene, e.g. with and without the level of detail (experiments/README.md, "Occlusion-driven
     level of detail"). Keep it equal to table2-head.xml's scene elements. -->
<scene name="table2-head-scene">
  <dataset name="head-ct-256"/>
  <transfer_function preset="isosurfaces" centres="-500 300 1200" half_width="100"
                     opacity="0.15" unit_length="sample"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.25" step_unit="voxel" brick_size="32"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
</scene>
