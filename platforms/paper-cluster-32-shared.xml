<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <!-- The cluster of Marchesin & Ma 2010 with its network read as *shared*: every transfer
       between nodes (and to the master) also crosses one 1 Gb/s backbone that all flows share,
       as a shared medium or a switch whose backplane carries one link's rate would. The paper
       defines "a cluster is a collection of multiple nodes connected by a shared network" and says
       the small datasets at 64 processors are "limited by the 1Gb network bandwidth"; whether its
       switch was non-blocking (paper-cluster-32.xml, the default) it does not say, so this is the
       other end of an uncertain parameter (experiments/README.md, "Paper scenes"). Everything
       else is paper-cluster-32.xml's, described there.

                              switch (router "switch") with one backbone that every flow shares
           ________________________|_______________________________________
          |              |                       |                         |
  render_link_0  render_link_1   ...   render_link_31           master-link
     1 Gb/s and 25 us per direction, SPLITDUPLEX: <link>_UP goes to the switch, _DOWN from it
          |              |                       |                         |
       node-0         node-1         ...      node-31                    master
     2 cores each (two single-core Opteron 252 sockets)             (same kind of node)
     each with a loopback render_link_<i>_loopback: 3.2 GB/s, 1 us (memory copy)

    Routes (one-way latency, bottleneck bandwidth):
      node-i -> node-j : render_link_i_UP, render_link_j_DOWN     50 us, 125 MB/s
      node-i -> master : render_link_i_UP, master-link_DOWN       50 us, 125 MB/s
      master -> node-j : master-link_UP, render_link_j_DOWN       50 us, 125 MB/s
      node-i -> node-i : render_link_i_loopback                    1 us, 3.2 GB/s
      master -> master : master-loopback                           1 us, 3.2 GB/s
    Under the default network model (LV08) every flow pays 13.01 x the route latency and gets
    0.97 x the bottleneck bandwidth; with network/model:CM02, network/TCP-gamma:0 and
    network/crosstraffic:0 a lone transfer of S bytes takes exactly latency + S / bandwidth.

    Numbers and sources:
    - bw="125MBps": Gigabit Ethernet line rate, 1 Gb/s = 125e6 B/s per direction (IEEE 802.3,
      full duplex, hence SPLITDUPLEX: a node can send and receive at full rate at once). TCP
      goodput on a 1500-byte MTU is about 94 % of that; LV08's 0.97 bandwidth factor stands in
      for it, CM02 uses the line rate as is.
    - lat="25us" per link: a small-message MPI ping-pong over GigE through one switch measures a
      half round-trip of 30-60 us on NICs of the paper's era (NIC + kernel TCP stack + switch);
      we take 50 us end to end and split it evenly over the two links a message crosses.
    - bb_bw="125MBps", bb_sharing_policy="SHARED": the backbone every route between two
      nodes, or between a node and the master, crosses besides the two links above; all such
      flows share its 125 MB/s (one Gigabit Ethernet link's rate). bb_lat="0us": the route's
      50 us stay as they are.
    - loopback_bw="3.2GBps": the Opteron 252's memory is dual-channel DDR-400, 6.4 GB/s peak
      (AMD Opteron 200-series specification); a copy reads and writes every byte, so a host-local
      message moves at most 3.2 GB/s. loopback_lat="1us": an intra-node hand-off (lock + cache
      line transfer, or an MPI shared-memory message) costs on the order of 1 us. SimGrid makes
      cluster loopbacks FATPIPE: concurrent host-local copies do not slow each other.
    - core="2": each node has two single-core Opteron 252 (2.6 GHz) sockets; SimGrid runs two
      concurrent executions at full speed and shares the cores among three or more.
    - speed: set by `sortlast calibrate-target` (experiments/README.md, "Calibration") from
      the paper's single-processor time (property paper_single_processor_ms: 2140 ms on one
      Opteron 252 for its 256^3 scene at step 0.5 voxel, experiments/scenes/paper-single-node.xml).
      The simulator prices work in reference operations (1 operation = 1 ns on one core of the
      calibration host); that scene costs W of them, so speed = W / 2.140 s and one
      simulated processor renders it in exactly the paper's time. Nothing else here is fitted to
      the paper. W changes with the kernel and the cost model: CI runs
      `sortlast calibrate-target --check` on this file (property calibration="paper").
  -->
  <zone id="paper-cluster-32-shared" routing="Full">
    <prop id="description" value="Marchesin and Ma 2010 cluster: 32 dual-Opteron 252 nodes, GigE, one shared 1 Gb/s backbone"/>

    <cluster id="render" prefix="node-" suffix="" radical="0-31" router_id="switch"
             speed="0.353761Gf" core="2"
             bw="125MBps" lat="25us" sharing_policy="SPLITDUPLEX"
             bb_bw="125MBps" bb_lat="0us" bb_sharing_policy="SHARED"
             loopback_bw="3.2GBps" loopback_lat="1us">
      <!-- Cluster properties are copied onto every node (and the zone). -->
      <prop id="role" value="render"/>
      <prop id="cpu" value="2x AMD Opteron 252, 2.6 GHz, 1 core each"/>
      <prop id="calibration" value="paper"/>
      <prop id="paper_single_processor_ms" value="2140"/>
    </cluster>

    <!-- The master gathers the final image. The paper does not describe it; we model one more
         node of the same kind on the same switch. Its own zone only holds its loopback. -->
    <zone id="master-zone" routing="Full">
      <host id="master" speed="0.353761Gf" core="2">
        <prop id="role" value="master"/>
        <prop id="cpu" value="2x AMD Opteron 252, 2.6 GHz, 1 core each"/>
        <prop id="calibration" value="paper"/>
        <prop id="paper_single_processor_ms" value="2140"/>
      </host>
      <!-- Same numbers and FATPIPE policy as the render nodes' cluster loopbacks. -->
      <link id="master-loopback" bandwidth="3.2GBps" latency="1us" sharing_policy="FATPIPE"/>
      <route src="master" dst="master"><link_ctn id="master-loopback"/></route>
    </zone>

    <!-- The master's port on the switch: the same 1 Gb/s, 25 us full-duplex link as a node's. -->
    <link id="master-link" bandwidth="125MBps" latency="25us" sharing_policy="SPLITDUPLEX"/>
    <!-- Two one-way routes, because the direction of a split-duplex link depends on the way
         the message goes: DOWN is switch -> master, UP is master -> switch. -->
    <zoneRoute src="render" dst="master-zone" gw_src="switch" gw_dst="master" symmetrical="NO">
      <link_ctn id="master-link" direction="DOWN"/>
    </zoneRoute>
    <zoneRoute src="master-zone" dst="render" gw_src="master" gw_dst="switch" symmetrical="NO">
      <link_ctn id="master-link" direction="UP"/>
    </zoneRoute>
  </zone>
</platform>
