<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, section 4: on 4 Xeon E5345 cores the single-node scene takes 498 ms
     with naive trilinear interpolation, 330 ms when gradient interpolation is skipped on fully
     transparent segments (a speedup of about 1.5), and 219 ms with nearest-neighbour
     interpolation. Scene and assumptions as in paper-single-node-xeon.xml; all three are
     predictions (the platform is calibrated on the 1-core, no-skip time). The paper does not
     say whether its nearest-neighbour time skips shading on transparent segments; assumed: it
     does (the row nearest + skip on). -->
<experiment name="paper-shading-skip">
  <dataset name="head-ct-256"/>
  <transfer_function preset="head-tents" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" classification="preintegrated"
          table_size="256" skip_opaque="on" termination="private"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="platform.xml" nodes="1" cores_per_node="4"/>
  <sweep>
    <param name="render@interpolation" values="trilinear nearest" label="interpolation"/>
    <param name="render@shading_skip" values="off on" label="shading_skip"/>
  </sweep>
  <paper source="Section 4 (shading skip)">
    <value interpolation="trilinear" shading_skip="off" quantity="render_s" value="0.498"/>
    <value interpolation="trilinear" shading_skip="on" quantity="render_s" value="0.330"/>
    <value interpolation="nearest" shading_skip="on" quantity="render_s" value="0.219"/>
  </paper>
</experiment>
