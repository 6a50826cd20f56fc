<?xml version="1.0"?>
<!-- The MPI backend's test scene: a 64^3 procedural supernova with nearly opaque shells (so
     that spans are exchanged), a 96x72 image, one render thread per rank, no early ray
     termination (so that the frame without occlusion is exact), compression and
     occlusion off and on (4 configurations). The node count is set with --set cluster@nodes=N
     to the number of ranks. -->
<experiment name="mpi-small">
  <dataset generator="supernova" size="64" seed="3"/>
  <transfer_function preset="isosurfaces" centres="0.4 0.7 1.0" half_width="0.08"
                     opacity="0.9" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="96" height="72"/>
  <render step="0.5" brick_size="16" termination="off" skip_opaque="false"/>
  <cluster platform="../../platforms/this-machine.xml" nodes="2" cores_per_node="1"
           placement="round-robin" network="exact"/>
  <occlusion threshold="20"/>
  <sweep>
    <param name="compositing@compression" values="none lzo"/>
    <param name="occlusion@enabled" values="false true"/>
  </sweep>
</experiment>
