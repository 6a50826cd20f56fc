<?xml version="1.0"?>
<!-- The project's default experiment: the paper's head CT (the Debian cranium resampled to 256^3,
     step 0.25 voxel as in the paper) on the paper's cluster, 1 to 8 dual-core nodes, without
     and with cross-node occlusion. 512x384 instead of the paper's 1024x768 so that the eight
     configurations run in a couple of minutes on a 2-core machine; for the paper's image size,
     override image@width=1024 and image@height=768
     on the command line (experiments/README.md, "Overrides"). -->
<experiment name="head-occlusion">
  <dataset name="head-ct-256"/>
  <transfer_function preset="head-tents" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="0" elevation="0" distance="549.87"/>
  <image width="512" height="384"/>
  <render step="0.25" step_unit="voxel" brick_size="32"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="../platforms/paper-cluster-32.xml" cores_per_node="2" network="exact"
           placement="one-per-host"/>
  <compositing compression="none"/>
  <occlusion threshold="100"/>
  <frames count="1"/>
  <sweep>
    <param name="cluster@nodes" values="1 2 4 8"/>
    <param name="occlusion@enabled" values="off on"/>
  </sweep>
</experiment>
