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
    - speed="1Gf" is the COST UNIT, not a measured speed: the simulator prices work in reference
      operations, 1 operation = 1 ns on one core of the calibration host, so 1Gf means "as fast
      as the calibration host" (property calibration="pending").
      TODO(calibration): the paper times its 256^3 scene at step 0.5 on one processor at
      1981 ms on the Xeon E5345 (property paper_single_processor_ms); once the calibration host
      has priced that scene at W operations, set speed = W / 1.981 s (i.e. 1e9 x W ns / 1981 ms)
      on both hosts, and calibration="done".
  -->
  <zone id="xeon-e5345-8core" routing="Full">
    <prop id="description" value="Marchesin and Ma 2010 single node: 2x Xeon E5345, 8 cores"/>

    <host id="node-0" speed="1Gf" core="8">
      <prop id="role" value="render"/>
      <prop id="cpu" value="2x Intel Xeon E5345, 2.33 GHz, 4 cores each"/>
      <prop id="calibration" value="pending"/>
      <prop id="paper_single_processor_ms" value="1981"/>
    </host>
    <host id="master" speed="1Gf" core="1">
      <prop id="role" value="master"/>
      <prop id="cpu" value="one core of the same node"/>
      <prop id="calibration" value="pending"/>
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
