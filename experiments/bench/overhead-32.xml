<?xml version="1.0"?>
<!-- Host overhead of the simulator: the 256^3 head at 1024x768 as the default scene, simulated on
     N nodes; compare host_wall_s with `sortlast render experiments/scenes/default.xml
     --dataset head-ct-256 --threads 1` (experiments/bench/README.md). -->
<experiment name="overhead-32">
  <dataset name="head-ct-256"/>
  <transfer_function preset="head-tents"/>
  <camera fov="30" distance="549.87"/>
  <image width="1024" height="768"/>
  <render step="0.5" brick_size="32" threads="1"/>
  <cluster platform="../../platforms/paper-cluster-32.xml" nodes="2"/>
  <sweep><param name="cluster@nodes" values="2 8 32"/></sweep>
</experiment>
