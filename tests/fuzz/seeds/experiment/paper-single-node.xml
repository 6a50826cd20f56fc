<?xml version="1.0"?>
<!-- The paper's single-node scene as this project assumes it (experiments/README.md,
     "Calibration"). Marchesin & Ma 2010 time "a simple scene (256x256x256 voxels and a step size
     of 0.5 voxels)" at 1981 ms on one Xeon E5345 core and 2140 ms on one Opteron 252, without
     saying which volume, transfer function, view or image size. Assumed here: the head CT
     resampled to 256^3 (the paper's third dataset is a 256^3 head CT), the transfer function and
     front view of the default scene, and the paper's image size for all its renderings,
     1024x768. Trilinear, pre-integrated, shaded, and shading skip OFF: the paper's 4-core time in
     the scaling series (498 ms) is the one it quotes for "naive tri-linear interpolation" before
     skipping gradient interpolation on transparent segments (330 ms). -->
<scene name="paper-single-node">
  <dataset name="head-ct-256"/>
  <transfer_function preset="head-tents" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" interpolation="trilinear"
          classification="preintegrated" table_size="256" shading_skip="off" skip_opaque="on"
          termination="private" threads="2"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
</scene>
