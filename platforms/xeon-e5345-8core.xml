<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <!-- The single-node machine of Marchesin & Ma 2010: one node of two quad-core Intel Xeon E5345
       (2.33 GHz) sockets, 8 cores, no network. See platforms/README.md for the numbers' sources.

         +======================================+        memory-link        +============+
         | node-0: 8 cores (2 x Xeon E5345)     |<=========================>|   master   |
         |  node-0-loopback (itself <-> itself) |  5.3 GB/s, 1 us, FATPIPE  |  (1 core)  |
         +======================================+                           +============+

    Routes (one-way latency, bandwidth):
      node-0 -> node-0 : node-0-loopback     1 us, 5.3 GB/s
      node-0 -> master : memory-link         1 us, 5.3 GB/s   (and back)
      master -> master : master-loopback     1 us, 5.3 GB/s

    Numbers and sources:
    - core="8": 2 sockets x 4 cores (Intel Xeon E5345 "Clovertown", 2.33 GHz, Intel ARK).
    - The master: in the paper's single-node test the final image stays on this machine. Every
      platform here names one host "master" so that the simulator is the same everywhere; on
      this one it stands for the gathering done inside the node, reached at memory-copy speed.
      It has its own core so that its small work does not take one of the 8 render cores.
    - 5.3 GB/s: a socket's front-side bus is 1333 MT/s x 8 B = 10.7 GB/s peak (Intel E5345
      specification); a copy reads and writes every byte through it, so at most 5.3 GB/s.
      1 us: an intra-node hand-off (lock + cache-line transfer, or an MPI shared-memory message)
      costs on the order of 1 us. FATPIPE, like SimGrid's cluster loopbacks: concurrent
      host-local copies do not slow each other.
    - speed: set by `sortlast calibrate-target` (experiments/README.md, "Calibration") from
      the paper's single-processor time (property paper_single_processor_ms: 1981 ms on one
      Xeon E5345 for its 256^3 scene at step 0.5 voxel, experiments/scenes/paper-single-node.xml).
      The simulator prices work in reference operations (1 operation = 1 ns on one core of the
      calibration host); that scene costs W of them, so speed = W / 1.981 s and one
      simulated processor renders it in exactly the paper's time. Nothing else here is fitted to
      the paper. W changes with the kernel and the cost model: CI runs
      `sortlast calibrate-target --check` on this file (property calibration="paper").
  -->
  <zone id="xeon-e5345-8core" routing="Full">
    <prop id="description" value="Marchesin and Ma 2010 single node: 2x Xeon E5345, 8 cores"/>

    <host id="node-0" speed="0.382155Gf" core="8">
      <prop id="role" value="render"/>
      <prop id="cpu" value="2x Intel Xeon E5345, 2.33 GHz, 4 cores each"/>
      <prop id="calibration" value="paper"/>
      <prop id="paper_single_processor_ms" value="1981"/>
    </host>
    <host id="master" speed="0.382155Gf" core="1">
      <prop id="role" value="master"/>
      <prop id="cpu" value="one core of the same node"/>
      <prop id="calibration" value="paper"/>
      <prop id="paper_single_processor_ms" value="1981"/>
    </host>

    <link id="node-0-loopback" bandwidth="5.3GBps" latency="1us" sharing_policy="FATPIPE"/>
    <link id="master-loopback" bandwidth="5.3GBps" latency="1us" sharing_policy="FATPIPE"/>
    <link id="memory-link" bandwidth="5.3GBps" latency="1us" sharing_policy="FATPIPE"/>

    <route src="node-0" dst="node-0"><link_ctn id="node-0-loopback"/></route>
    <route src="master" dst="master"><link_ctn id="master-loopback"/></route>
    <route src="node-0" dst="master"><link_ctn id="memory-link"/></route>
  </zone>
</platform>
