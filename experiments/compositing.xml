<?xml version="1.0"?>
<!-- The compositing study (issue 17; experiments/README.md, "The compositing study"): which
     compositing algorithm is fastest where, with and without cross-node occlusion, and how
     often the planner (compositing@algorithm="auto") picks one within 5 % of the fastest.
     Direct send, binary swap, radix-k (IceT's k = 8), tree and auto, x encodings raw, LZO and
     sparse run-length, x occlusion off and on, x 2 ... 1024 nodes (powers of two), x the
     paper's GigE cluster and the same nodes on 10 GbE (1024 hosts each, platforms/README.md),
     x two scenes: "small" (fov 40: the volume covers about a third of the frame) and "large"
     (fov 16: it fills the frame). 1200 configurations.
     Sized for a 2-core machine: a 256x192 frame and a 96^3 procedural supernova in 8^3 bricks
     (1728 bricks: enough for 1024 nodes), one core per node. From 256 nodes the default
     fidelity (balanced) queues the messages instead of SimGrid flows (sim/README.md,
     "Fidelity levels"): a 1024-node configuration then takes 1-3 s of host time, against
     246 s for direct send under full fidelity.
     The paper's 1024x768 frames and 256^3+ data would take hours; the pattern costs scale
     with the frame's pixels, the render with the data: a study of compositing, not a
     reproduction. -->
<experiment name="compositing">
  <dataset generator="supernova" size="96" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="1"/>
  <camera projection="perspective" fov="40" azimuth="30" elevation="20"/>
  <image width="256" height="192"/>
  <render step="0.5" step_unit="voxel" brick_size="8"/>
  <cluster platform="../platforms/paper-cluster-1024.xml" cores_per_node="1" network="exact"/>
  <compositing algorithm="direct-send"/>
  <occlusion threshold="100"/>
  <sweep>
    <param name="cluster@platform" label="platform"
           values="../platforms/paper-cluster-1024.xml ../platforms/ten-gige-cluster-1024.xml"/>
    <param name="camera@fov" label="scene" values="40 16"/>
    <param name="compositing@encoding" values="raw lzo rle"/>
    <param name="occlusion@enabled" values="off on"/>
    <param name="compositing@algorithm" values="direct-send binary-swap radix-k tree auto"/>
    <param name="cluster@nodes" values="2 4 8 16 32 64 128 256 512 1024"/>
  </sweep>
</experiment>
