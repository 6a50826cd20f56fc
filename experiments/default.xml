<?xml version="1.0"?>
<!-- The project's default experiment, the one `bash bootstrap.sh run` simulates: the Debian head
     CT (256x256x108 HU, 0.957 x 0.957 x 1.5 mm) seen from the front on 1 to 32 dual-core nodes of
     the paper's cluster, with and without LZO compression and cross-node occlusion.
     Why occlusion shows here: bone is opaque. From 1200 HU the transfer function gives 0.9 per
     mm, so a ray that crosses 3 mm of skull keeps less than 0.1^3 of its light, below the
     threshold at which a pixel counts as opaque (1 - 0.0016 with this shading); OPAQUE_FACT
     The nodes holding the front of the head send those pixels' spans to the nodes behind, which
     skip their rays and send empty pixels there, which LZO shrinks. Skin and soft tissue are the
     default scene's transparent tents (0.15 per mm).
     Small so that a first run takes seconds: 256x192 pixels, step 0.5 voxel, the head as it is
     (not resampled to 256^3); RUN_TIME. For the paper's image, override image@width=1024
     image@height=768 (experiments/README.md, "Overrides"). -->
<experiment name="default">
  <dataset name="head-ct"/>
  <transfer_function name="head-bone" unit_length="1">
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
  <image width="256" height="192"/>
  <render step="0.5" step_unit="voxel" brick_size="32"/>
  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>
  <cluster platform="../platforms/paper-cluster-32.xml" cores_per_node="2" network="exact"
           placement="one-per-host"/>
  <occlusion threshold="100"/>
  <frames count="1"/>
  <sweep>
    <param name="cluster@nodes" values="1 2 4 8 16 32"/>
    <param name="compositing@compression" values="none lzo"/>
    <param name="occlusion@enabled" values="off on"/>
  </sweep>
</experiment>
