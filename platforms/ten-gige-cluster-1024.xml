<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <!-- The faster platform of the compositing study (experiments/compositing.xml): the paper's
       nodes (dual Opteron 252, the same calibrated speed, cores and loopback as
       platforms/paper-cluster-64.xml) on a non-blocking 10 Gigabit Ethernet switch, 1024 of
       them plus the master. Only the network differs from paper-cluster-1024.xml, so what
       changes between the two is what the network does to each compositing pattern.
       Topology and routes as in paper-cluster-64.xml: node-i -> node-j crosses
       render_link_i_UP, render_link_j_DOWN.
       Numbers (platforms/README.md, "The 10 GbE cluster", says where they come from):
         bandwidth 1.25 GB/s per direction: the 10GBASE line rate, 10 Gb/s (IEEE 802.3ae),
           full duplex -> SPLITDUPLEX;
         latency 5 us per link, 10 us node to node: small-message MPI half round-trip over
           10 GbE with the kernel's TCP stack through one switch.
  -->
  <zone id="ten-gige-cluster-1024" routing="Full">
    <prop id="description" value="1024 dual-Opteron 252 nodes, 10 GbE"/>

    <cluster id="render" prefix="node-" suffix="" radical="0-1023" router_id="switch"
             speed="0.353761Gf" core="2"
             bw="1.25GBps" lat="5us" sharing_policy="SPLITDUPLEX"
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

    <!-- The master's port on the switch: the same 10 Gb/s, 5 us full-duplex link as a node's. -->
    <link id="master-link" bandwidth="1.25GBps" latency="5us" sharing_policy="SPLITDUPLEX"/>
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
