<?xml version="1.0"?>
<!-- Held out of the cost model's fit (sortlast calibrate, experiments/README.md "Calibration"):
     a dataset the calibration scenes do not have, the procedural beetle stand-in at 256^3, with
     the two transparent isosurfaces of table2-beetle.xml (soft tissue and cuticle, 30 % per mm),
     seen from the other side at a lower elevation. Only its whole frames are timed, after the
     fit, and priced by the fitted model. -->
<scene name="heldout-beetle">
  <dataset generator="beetle" size="256" seed="1"/>
  <transfer_function preset="isosurfaces" centres="1200 2400" half_width="300" opacity="0.3"
                     unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="-60" elevation="10"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" threads="2"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
</scene>
