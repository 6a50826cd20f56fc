<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, section 4, single node: the 256^3 scene at step 0.5 voxel on one of the
     cluster's dual Opteron 252 (2.6 GHz) nodes: 2140 ms on 1 processor, 1074 ms on 2. The
     1-processor time calibrates the platform (sortlast calibrate-target); the 2-processor row
     is a prediction. Scene and assumptions as in paper-single-node-xeon.xml. -->
<experiment name="paper-single-node-opteron">
  <dataset name="head-ct-256"/>
  <transfer_function preset="head-tents" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" step_unit="voxel" brick_size="32" interpolation="trilinear"
          classification="preintegrated" table_size="256" shading_skip="off" skip_opaque="on"
          termination="private"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="platform.xml" nodes="1" cores_per_node="1"/>
  <sweep>
    <param name="cluster@cores_per_node" values="1 2"/>
  </sweep>
  <paper source="Section 4 (single node)">
    <value processors="1" quantity="render_s" value="2.140" source="Section 4 (calibration)"/>
    <value processors="2" quantity="render_s" value="1.074"/>
  </paper>
</experiment>
