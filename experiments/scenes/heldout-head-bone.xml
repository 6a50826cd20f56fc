<?xml version="1.0"?>
<!-- Held out of the cost model's fit (sortlast calibrate, experiments/README.md "Calibration"):
     the head CT under another transfer function and view than the default scene's: skin and soft
     tissue as its tents (15 % per mm), bone opaque (90 % per mm from 1200 HU, as in
     table2-head.xml), so that rays terminate early and bricks behind the skull are skipped; seen
     from the left side. Only its whole frames are timed, after the fit, and priced by it. -->
<scene name="heldout-head-bone">
  <dataset name="head-ct"/>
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
  <camera projection="perspective" fov="30" azimuth="90" elevation="10" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" interpolation="trilinear"
          classification="preintegrated" table_size="256" shading_skip="on" skip_opaque="on"
          termination="private" threads="2"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
</scene>
