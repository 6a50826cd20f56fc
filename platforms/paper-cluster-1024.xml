<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <!-- The paper's cluster (Marchesin & Ma 2010) extended to 1024 render nodes: the same nodes,
       links, switch and master as platforms/paper-cluster-64.xml (topology sketch, numbers and
       their sources are there), only more of them. For the compositing study
       (experiments/compositing.xml: direct send, binary swap, radix-k and tree up to 1024
       nodes). The switch stays non-blocking: a real 1024-port GigE fabric would be a tree of
       switches with oversubscribed uplinks, which this model leaves out (so every algorithm
       sees the same per-node links, and only the pattern differs).
  -->
  <zone id="paper-cluster-1024" routing="Full">
    <prop id="description" value="Marchesin and Ma 2010 cluster extended to 1024 dual-Opteron 252 nodes, GigE"/>

    <cluster id="render" prefix="node-" suffix="" radical="0-1023" router_id="switch"
             speed="0.353761Gf" core="2"
             bw="125MBps" lat="25us" sharing_policy="SPLITDUPLEX"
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
