<?xml version="1.0"?>
<!-- Marchesin & Ma 2010, section 4, single node: the 256^3 scene at step 0.5 voxel on 1, 2, 4
     and 8 cores of the two-socket Xeon E5345 (2.33 GHz) node: 1981, 994, 498, 249 ms. The scene
     is experiments/scenes/paper-single-node.xml (what is assumed: experiments/README.md,
     "Calibration"). The 1-core time calibrates the platform (sortlast calibrate-target), so its
     row agrees by construction; the 2-, 4- and 8-core rows are predictions of the intra-node
     load balancing and dependency-respecting blending. Times compared: render_s (the paper
     times rendering; the single node's final send to the master is not part of it). -->
<experiment name="paper-single-node-xeon">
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
    <param name="cluster@cores_per_node" values="1 2 4 8"/>
  </sweep>
  <paper source="Section 4 (single node)">
    <value processors="1" quantity="render_s" value="1.981" source="Section 4 (calibration)"/>
    <value processors="2" quantity="render_s" value="0.994"/>
    <value processors="4" quantity="render_s" value="0.498"/>
    <value processors="8" quantity="render_s" value="0.249"/>
  </paper>
</experiment>
