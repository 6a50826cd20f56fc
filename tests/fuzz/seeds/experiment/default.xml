<?xml version="1.0"?>
<!-- The default scene: the Debian head CT (Cranium.inv3, 256x256x108 int16 HU) seen from the
     front, three transparent tents over Hounsfield units (skin, soft tissue, bone), shaded with a
     headlight, 1024x768, step 0.5 voxel (of the smallest spacing, 0.957 mm). -->
<scene name="head-ct-front">
  <dataset name="head-ct"/>
  <transfer_function preset="head-tents" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" interpolation="trilinear"
          classification="preintegrated" table_size="256" shading_skip="on" skip_opaque="on"
          termination="private" threads="2"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
</scene>
