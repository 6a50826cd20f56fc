<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <!-- This very machine, the calibration host: a KVM guest with 2 vCPUs of an Intel Xeon
       (CPU family 6, model 167, 2.6 GHz, AVX-512; `nproc` = 2, /proc/cpuinfo), 23 GB of memory.
       See platforms/README.md for the numbers' sources.

         +======================================+        memory-link        +============+
         | node-0: 2 cores                      |<=========================>|   master   |
         |  node-0-loopback (itself <-> itself) |   8 GB/s, 1 us, FATPIPE   |  (1 core)  |
         +======================================+                           +============+

    Routes (one-way latency, bandwidth):
      node-0 -> node-0 : node-0-loopback     1 us, 8 GB/s
      node-0 -> master : memory-link         1 us, 8 GB/s   (and back)
      master -> master : master-loopback     1 us, 8 GB/s

    "N processes on this machine" (measured-vs-simulated runs): place all N simulated nodes on
    node-0 (sortlast::sim::place_nodes with Placement::RoundRobin) rather than on N hosts of one
    core each. SimGrid then shares node-0's 2 cores among every execution running at that
    moment, as the OS scheduler shares them among the N processes (an idle process waiting for
    a message leaves its share to the others), and messages between co-located nodes take the
    loopback, as they do between processes of one machine. N hosts of core="1" would instead
    give every process a whole core, twice too fast at N = 4.

    Numbers and sources:
    - core="2": `nproc` on this machine.
    - speed="1Gf": exact by definition, not a placeholder: the simulator prices work in reference
      operations, 1 operation = 1 ns on one core of the calibration host, and this machine is
      the calibration host (property calibration="reference").
    - 8 GB/s: memcpy of a 1 GiB buffer measured here (best of 5, two runs on the loaded
      machine: 7.8 and 10.7 GB/s; we keep the lower, rounded). Copies that fit in the 480 MB L3
      run faster (15-33 GB/s for 1-16 MiB), so this is conservative for small messages.
      1 us: an intra-node hand-off (lock + cache-line transfer, or an MPI shared-memory message)
      costs on the order of 1 us. FATPIPE, like SimGrid's cluster loopbacks: concurrent
      host-local copies do not slow each other.
    - The master has its own core so that its small work does not take a render core; every
      platform names one host "master" so that the simulator is the same everywhere.
  -->
  <zone id="this-machine" routing="Full">
    <prop id="description" value="the calibration host: 2 vCPU Xeon (KVM), 2.6 GHz"/>

    <host id="node-0" speed="1Gf" core="2">
      <prop id="role" value="render"/>
      <prop id="cpu" value="2 vCPU Intel Xeon (KVM, family 6 model 167), 2.6 GHz"/>
      <prop id="calibration" value="reference"/>
    </host>
    <host id="master" speed="1Gf" core="1">
      <prop id="role" value="master"/>
      <prop id="cpu" value="one vCPU of the same machine"/>
      <prop id="calibration" value="reference"/>
    </host>

    <link id="node-0-loopback" bandwidth="8GBps" latency="1us" sharing_policy="FATPIPE"/>
    <link id="master-loopback" bandwidth="8GBps" latency="1us" sharing_policy="FATPIPE"/>
    <link id="memory-link" bandwidth="8GBps" latency="1us" sharing_policy="FATPIPE"/>

    <route src="node-0" dst="node-0"><link_ctn id="node-0-loopback"/></route>
    <route src="master" dst="master"><link_ctn id="master-loopback"/></route>
    <route src="node-0" dst="master"><link_ctn id="memory-link"/></route>
  </zone>
</platform>
