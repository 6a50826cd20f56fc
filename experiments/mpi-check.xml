<?xml version="1.0"?>
<!-- Measured against simulated (experiments/mpi_check.py): the head CT with opaque bone (the
     Table 2 head transfer function, so that occlusion has pixels to exchange), 512x384, step
     0.5 voxel, one render thread per rank, compression and occlusion off and on. The node
     count is the number of MPI ranks (--set cluster@nodes=N). For the simulation, the platform
     is the one `sortlast calibrate-network` measured (--set cluster@platform=FILE): every node
     on the machine's one host (placement round-robin: N processes share its cores, as the OS
     shares them), links priced exactly as measured (network exact). -->
<experiment name="mpi-check">
  <dataset name="head-ct-256"/>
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
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="512" height="384"/>
  <render step="0.5" step_unit="voxel" brick_size="32"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="../platforms/this-machine.xml" nodes="1" cores_per_node="1"
           placement="round-robin" network="exact"/>
  <occlusion threshold="100"/>
  <sweep>
    <param name="compositing@compression" values="none lzo"/>
    <param name="occlusion@enabled" values="off on"/>
  </sweep>
</experiment>
