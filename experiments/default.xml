<?xml version="1.0"?>
<!-- The project's default experiment, the one `bash bootstrap.sh run` simulates and summarises
     (experiments/summary.py): the Debian head CT (256x256x108 HU, 0.957 x 0.957 x 1.5 mm) seen
     from the front on 1 to 32 dual-core nodes of the paper's cluster (2 to 64 processors), with
     and without LZO compression and cross-node occlusion: 24 configurations.
     Why pixels go opaque here: bone is opaque. From 1200 HU the transfer function gives 0.9 per
     mm, so a ray that crosses 3 mm of skull keeps less than 0.1^3 of its light, below the
     threshold at which a pixel counts as opaque (1 - 0.0016 with this shading): on one node
     7203 of the head's 13565 pixels end opaque. Nodes holding the front of the head send those
     pixels' spans to the nodes behind, which skip their rays and send empty pixels there.
     Skin and soft tissue are the default scene's transparent tents (0.15 per mm).
     What it shows (bash bootstrap.sh run prints it per node count): LZO gains 2-6 % from 4 nodes
     on; occlusion saves rays (8 nodes: 1662 ray-brick pairs of 105901) but costs 2-3 % of the
     frame from 2 nodes on, because the slowest node (at 8 nodes node 6: 9.36 ms of render)
     receives no spans that help it while its communication actor's scans share its cores
     (9.60 ms with occlusion). That is this model's answer for this scene, not the paper's
     (Table 2: occlusion faster at 64 processors).
     Small so that a first run takes seconds: 256x192 pixels, step 0.5 voxel, the head as it is
     (not resampled to 256^3): 9.4 s on 2 shared cores with --jobs 2, the summary included. For
     the paper's image, override image@width=1024 image@height=768 (experiments/README.md,
     "Overrides"). -->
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
