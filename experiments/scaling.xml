<?xml version="1.0"?>
<!-- The scaling study (experiments/README.md, "The scaling study"; experiments/scaling.py runs
     it): the paper's approach past its 64 processors. Strong scaling of the procedural
     supernova at 512^3 from 64 to 4096 nodes of the paper's dual-Opteron node, on its GigE
     switch and on InfiniBand EDR (platforms/README.md), with direct send and with the planner's
     pick among the compositing algorithms (compositing@algorithm=auto), without and with LZO
     and cross-node occlusion. Weak scaling (scaling.py) runs this file with the volume grown
     with the node count (--set dataset@size, --set cluster@nodes).
     The scene is Table 2's supernova (15 % transparent isosurfaces, opacity per sample), at
     512x512 and a step of 0.5 voxel in 16^3 bricks (32768 bricks: 8 a node at 4096 nodes), so
     that a configuration at 4096 nodes simulates in seconds on a 2-core machine; one
     configuration's real rendering is the whole volume's, whatever the node count. -->
<experiment name="scaling">
  <dataset generator="supernova" size="512" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="sample"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="512" height="512"/>
  <render step="0.5" step_unit="voxel" brick_size="16"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="../platforms/paper-cluster-4096.xml" cores_per_node="2" network="exact"/>
  <occlusion threshold="100"/>
  <sweep>
    <param name="cluster@platform" label="platform"
           values="../platforms/paper-cluster-4096.xml ../platforms/ib-edr-cluster-4096.xml"/>
    <param name="compositing@algorithm" values="direct-send auto"/>
    <param name="compositing@compression" values="none lzo"/>
    <param name="occlusion@enabled" values="off on"/>
    <param name="cluster@nodes" values="64 128 256 512 1024 2048 4096"/>
  </sweep>
</experiment>
