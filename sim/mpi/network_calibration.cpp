// `sortlast calibrate-network` (sim/mpi/mpi_backend.h): ping-pong between MPI ranks, a fit of
// latency and bandwidth, and a SimGrid platform of the measured machine(s).
#include <mpi.h>

#include <pugixml.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "kernel/util/atomic_file.h"
#include "sim/mpi/mpi_backend.h"
#include "sim/network_capacity.h"
#include "sim/transport/mpi_communicator.h"
#include "sim/runner.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;

constexpr int kPingTag = 200;

// Median one-way seconds of `repetitions` round trips of `bytes` between rank 0 and `peer`
// (rank 0 only; the peer echoes, every other rank idles in the barrier).
double ping_pong(int peer, size_t bytes, int repetitions, std::vector<char>& buffer) {
  const int rank = world_rank();
  std::vector<double> trips;
  const int count = int(bytes);
  for (int i = 0; i < repetitions + 2; ++i) {  // two warm-up trips
    if (rank == 0) {
      const double t0 = MPI_Wtime();
      check_mpi(MPI_Send(buffer.data(), count, MPI_BYTE, peer, kPingTag, MPI_COMM_WORLD),
                "MPI_Send");
      check_mpi(MPI_Recv(buffer.data(), count, MPI_BYTE, peer, kPingTag, MPI_COMM_WORLD,
                         MPI_STATUS_IGNORE),
                "MPI_Recv");
      if (i >= 2) trips.push_back((MPI_Wtime() - t0) / 2);
    } else if (rank == peer) {
      check_mpi(MPI_Recv(buffer.data(), count, MPI_BYTE, 0, kPingTag, MPI_COMM_WORLD,
                         MPI_STATUS_IGNORE),
                "MPI_Recv");
      check_mpi(MPI_Send(buffer.data(), count, MPI_BYTE, 0, kPingTag, MPI_COMM_WORLD),
                "MPI_Send");
    }
  }
  if (trips.empty()) return 0;
  std::nth_element(trips.begin(), trips.begin() + trips.size() / 2, trips.end());
  return trips[trips.size() / 2];
}

struct Sample {
  size_t bytes;    // per message
  double seconds;  // one way, median
};

constexpr int kIncastTag = 201;

// Median seconds from a barrier until rank 0 holds `bytes` from each of `senders` (all sending
// at once, the pattern of the final gather), over `repetitions` after one warm-up. Rank 0
// posts its receives before the barrier, so the clock starts when the senders may start.
// Every rank calls it (the barriers); ranks outside `senders` only wait.
double incast(const std::vector<int>& senders, size_t bytes, int repetitions) {
  const int rank = world_rank();
  const bool sender = std::find(senders.begin(), senders.end(), rank) != senders.end();
  const int count = int(bytes);
  std::vector<char> buffer(rank == 0 ? bytes * senders.size() : sender ? bytes : 0);
  std::vector<MPI_Request> requests(rank == 0 ? senders.size() : 0);
  std::vector<double> times;
  for (int i = 0; i < repetitions + 1; ++i) {
    for (size_t k = 0; k < requests.size(); ++k)
      check_mpi(MPI_Irecv(buffer.data() + k * bytes, count, MPI_BYTE, senders[k], kIncastTag,
                          MPI_COMM_WORLD, &requests[k]),
                "MPI_Irecv");
    check_mpi(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
    const double t0 = MPI_Wtime();
    if (sender)
      check_mpi(MPI_Send(buffer.data(), count, MPI_BYTE, 0, kIncastTag, MPI_COMM_WORLD),
                "MPI_Send");
    if (rank == 0) {
      check_mpi(MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE),
                "MPI_Waitall");
      if (i >= 1) times.push_back(MPI_Wtime() - t0);
    }
  }
  if (times.empty()) return 0;
  std::nth_element(times.begin(), times.begin() + times.size() / 2, times.end());
  return times[times.size() / 2];
}

// One series of an incast (`senders` ranks to rank 0) or an exchange (`senders` members, each
// to every other), per message size.
struct Series {
  int senders = 0;
  std::vector<Sample> samples;
};

constexpr int kExchangeTag = 202;

// Median seconds from a barrier until every one of `members` holds `bytes` from each of the
// others, all sending at once: the direct send's pattern, where every link carries traffic both
// ways. Receives are posted before the barrier; the time is the slowest member's (rank 0 gets
// it). Every rank calls it (the barriers and the reduction); non-members only wait.
double exchange(const std::vector<int>& members, size_t bytes, int repetitions) {
  const int rank = world_rank();
  const auto me = std::find(members.begin(), members.end(), rank);
  const bool member = me != members.end();
  const size_t peers = member ? members.size() - 1 : 0;
  const int count = int(bytes);
  std::vector<char> in(bytes * peers), out(member ? bytes : 0);
  std::vector<MPI_Request> requests(2 * peers);
  std::vector<double> times;
  for (int i = 0; i < repetitions + 1; ++i) {
    size_t k = 0;
    for (int peer : members)
      if (member && peer != rank) {
        check_mpi(MPI_Irecv(in.data() + k * bytes, count, MPI_BYTE, peer, kExchangeTag,
                            MPI_COMM_WORLD, &requests[k]),
                  "MPI_Irecv");
        ++k;
      }
    check_mpi(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
    const double t0 = MPI_Wtime();
    for (int peer : members)
      if (member && peer != rank) {
        check_mpi(MPI_Isend(out.data(), count, MPI_BYTE, peer, kExchangeTag, MPI_COMM_WORLD,
                            &requests[k]),
                  "MPI_Isend");
        ++k;
      }
    check_mpi(MPI_Waitall(int(peers), requests.data(), MPI_STATUSES_IGNORE), "MPI_Waitall");
    double mine = member ? MPI_Wtime() - t0 : 0, slowest = 0;
    check_mpi(MPI_Waitall(int(peers), requests.data() + peers, MPI_STATUSES_IGNORE),
              "MPI_Waitall");
    check_mpi(MPI_Reduce(&mine, &slowest, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD),
              "MPI_Reduce");
    if (i >= 1) times.push_back(slowest);
  }
  std::nth_element(times.begin(), times.begin() + std::ptrdiff_t(times.size() / 2), times.end());
  return times[times.size() / 2];
}

// t(s) = latency + s / bandwidth, from the two regimes a frame uses: occlusion spans and control
// messages are 10 B - 1 KiB, fragments and tiles 64 KiB - 16 MiB. The latency is the mean one-way
// time of the messages up to 1 KiB (less their bytes at the fitted bandwidth); the bandwidth is
// the least-squares slope, in absolute time, of the messages from 64 KiB on (or of the larger
// half of the sizes when none is that large). One line through every size on relative error
// lets the many small sizes set the slope too: over TCP with a shaped link, sizes near the
// socket and shaper buffers (4-64 KiB) pass faster than the line rate, and such a fit reported
// 133-176 MB/s on a 1 Gbit/s link that carries 1 MiB at 117 MB/s.
struct Fit {
  double latency_s = 0, bandwidth_Bps = 0;
  double max_relative_error = 0;
};

namespace {

constexpr size_t kSmallMessageBytes = 1024;
constexpr size_t kLargeMessageBytes = 64 * 1024;

// The samples whose size is at least `from`, or the larger half of the sizes if none is.
std::vector<Sample> large_samples(const std::vector<Sample>& samples, size_t from) {
  std::vector<Sample> large;
  for (const Sample& s : samples)
    if (s.bytes >= from) large.push_back(s);
  if (!large.empty()) return large;
  std::vector<size_t> sizes;
  for (const Sample& s : samples) sizes.push_back(s.bytes);
  std::sort(sizes.begin(), sizes.end());
  const size_t median = sizes[sizes.size() / 2];
  for (const Sample& s : samples)
    if (s.bytes >= median) large.push_back(s);
  return large;
}

double mean_small_time(const std::vector<Sample>& samples, double bandwidth) {
  double sum = 0;
  int n = 0;
  for (const Sample& s : samples)
    if (s.bytes <= kSmallMessageBytes) {
      sum += s.seconds - double(s.bytes) / bandwidth;
      ++n;
    }
  if (n > 0) return sum / n;
  double least = samples.front().seconds;  // no small message: the fastest one bounds it
  for (const Sample& s : samples) least = std::min(least, s.seconds - double(s.bytes) / bandwidth);
  return least;
}

// Slope through the origin of (bytes, seconds - latency): seconds per byte.
double seconds_per_byte(const std::vector<Sample>& large, double latency) {
  double sxx = 0, sxy = 0;
  for (const Sample& s : large) {
    const double x = double(s.bytes);
    sxx += x * x;
    sxy += x * (s.seconds - latency);
  }
  return sxx > 0 ? sxy / sxx : 0.0;
}

}  // namespace

Fit fit(const std::vector<Sample>& samples) {
  SL_CHECK(!samples.empty());
  const std::vector<Sample> large = large_samples(samples, kLargeMessageBytes);
  Fit f;
  f.bandwidth_Bps = 1e12;
  // Latency and slope depend on each other only through small terms: two rounds settle them.
  for (int round = 0; round < 2; ++round) {
    f.latency_s = std::max(1e-9, mean_small_time(samples, f.bandwidth_Bps));
    const double slope = seconds_per_byte(large, f.latency_s);
    f.bandwidth_Bps = slope > 0 ? 1.0 / slope : 1e12;
  }
  for (const Sample& s : samples) {
    const double model = f.latency_s + double(s.bytes) / f.bandwidth_Bps;
    f.max_relative_error = std::max(f.max_relative_error, std::abs(model - s.seconds) / s.seconds);
  }
  return f;
}

// A series' time against the bytes one receiver takes in, `messages_in` messages of each size
// (an incast: every sender's, onto rank 0; an exchange: every other member's, onto each member
// at once): its latency and the bandwidth those messages share.
Fit fit_series(const Series& series, int messages_in) {
  std::vector<Sample> total;
  for (const Sample& s : series.samples)
    total.push_back({s.bytes * size_t(messages_in), s.seconds});
  return fit(total);
}

std::vector<size_t> message_sizes(size_t max_bytes) {
  std::vector<size_t> sizes;
  for (size_t s = 1; s <= max_bytes; s *= 4) sizes.push_back(s);
  if (sizes.back() != max_bytes) sizes.push_back(max_bytes);
  return sizes;
}

// speed and core of the reference platform's host `id`, as written there.
struct HostSpec {
  std::string speed = "1Gf", cores = "1";
};

HostSpec reference_host(const std::string& file, const std::string& id) {
  pugi::xml_document doc;
  const pugi::xml_parse_result ok = doc.load_file(file.c_str());
  if (!ok)
    throw UserError(SourceLocation{file, 0, "--reference-platform"},
                    std::string("cannot read the platform: ") + ok.description());
  const pugi::xpath_node host = doc.select_node(("//host[@id='" + id + "']").c_str());
  if (!host)
    throw UserError(SourceLocation{file, 0, "--reference-platform"}, "has no host \"" + id + "\"");
  HostSpec h;
  h.speed = host.node().attribute("speed").as_string("1Gf");
  h.cores = host.node().attribute("core").as_string("1");
  return h;
}

std::string seconds_text(double s) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3fus", s * 1e6);
  return buf;
}

std::string bandwidth_text(double bps) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.4gMBps", bps / 1e6);
  return buf;
}

std::string fit_comment(const char* what, const Fit& f, const std::vector<Sample>& samples) {
  std::string s = std::string("    ") + what + ": latency " + seconds_text(f.latency_s) +
                  ", bandwidth " + bandwidth_text(f.bandwidth_Bps) +
                  " (fit of one-way MPI times; largest relative misfit " +
                  std::to_string(int(std::lround(f.max_relative_error * 100))) + " %)\n";
  for (const Sample& m : samples) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "      %9zu B: %10.2f us measured, %10.2f us fitted\n",
                  m.bytes, m.seconds * 1e6,
                  (f.latency_s + double(m.bytes) / f.bandwidth_Bps) * 1e6);
    s += buf;
  }
  return s;
}

// The platform comment for an incast (`exchange` false) or an exchange series.
std::string series_comment(const Series& series, bool exchange) {
  const int messages_in = exchange ? series.senders - 1 : series.senders;
  const Fit f = fit_series(series, messages_in);
  std::string s =
      exchange ? "    exchange, " + std::to_string(series.senders) +
                     " machines each sending to every other at once: latency "
               : "    incast, " + std::to_string(series.senders) +
                     " machines sending to rank 0 at once: latency ";
  s += seconds_text(f.latency_s) + ", shared bandwidth " + bandwidth_text(f.bandwidth_Bps) +
       (exchange ? " (fit of the time until every machine holds every message against the bytes "
                   "each receives"
                 : " (fit of the time until rank 0 holds every message against the bytes it "
                   "receives") +
       "; largest relative misfit " +
       std::to_string(int(std::lround(f.max_relative_error * 100))) + " %)\n";
  for (const Sample& m : series.samples) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "      %9zu B each: %10.2f us measured, %10.2f us fitted\n",
                  m.bytes, m.seconds * 1e6,
                  (f.latency_s + double(m.bytes * size_t(messages_in)) / f.bandwidth_Bps) * 1e6);
    s += buf;
  }
  return s;
}

// The switching capacity of a series of exchanges (sim/network_capacity.h), 0 when none shows.
double switching_capacity(const std::vector<Series>& exchanges, double link_Bps) {
  std::vector<ExchangeTime> largest;
  for (const Series& series : exchanges) {
    if (series.samples.empty()) continue;
    const auto most = std::max_element(
        series.samples.begin(), series.samples.end(),
        [](const Sample& a, const Sample& b) { return a.bytes < b.bytes; });
    largest.push_back({series.senders, double(most->bytes), most->seconds});
  }
  return sim::switching_capacity(largest, link_Bps, double(kLargeMessageBytes));
}

// The platform comment for a switching capacity (0: none).
std::string switching_comment(double capacity, double link_Bps, int machines) {
  if (!(capacity > 0)) return "";
  return "    switching: the exchanges moved at most " + bandwidth_text(capacity) +
         " in all, against " + bandwidth_text(machines * link_Bps) + " for " +
         std::to_string(machines) + " links at once: every route between machines also crosses "
         "the shared link \"switch\" of that bandwidth (a switch that blocks, or an emulated "
         "cluster's software bridge on the machine's own cores)\n";
}

// One direction of a route between two hosts, as a <route symmetrical="NO">; each link is
// "ID" or "ID UP"/"ID DOWN" (a direction of a SPLITDUPLEX link).
std::string one_way_route(const std::string& src, const std::string& dst,
                          const std::vector<std::string>& links) {
  std::string x = "    <route src=\"" + src + "\" dst=\"" + dst + "\" symmetrical=\"NO\">";
  for (const std::string& link : links) {
    const size_t blank = link.find(' ');
    x += "<link_ctn id=\"" + link.substr(0, blank) + "\"";
    if (blank != std::string::npos) x += " direction=\"" + link.substr(blank + 1) + "\"";
    x += "/>";
  }
  return x + "</route>\n";
}

// The platform: render hosts node-<i>, one per distinct machine (processor name), in the order
// of their first rank, and the master on node-0's machine. Messages within a machine take its
// loopback (the shared-memory fit), between machines the two hosts' links to a switch (the
// network fit, each link half its latency). The links are full duplex (SPLITDUPLEX), as
// Ethernet is: a host's sends do not slow its receives, which the direct send, where every
// node sends and receives at once, depends on. When the exchanges show a switch that cannot
// carry every link at once (sim/network_capacity.h), every route between machines also crosses
// one shared link "switch" of the capacity they showed. Use it with cluster@network="exact"
// (no LV08 correction factors: the fitted numbers are already what a transfer takes) and, when
// several ranks share a machine, cluster@placement="round-robin".
std::string platform_text(const std::vector<std::string>& machines, int ranks,
                          const HostSpec& node, const HostSpec& master, const Fit& local,
                          const std::vector<Sample>& local_samples, const Fit* network,
                          const std::vector<Sample>& network_samples,
                          const std::vector<Series>& incasts,
                          const std::vector<Series>& exchanges) {
  std::string x = "<?xml version='1.0'?>\n<!DOCTYPE platform SYSTEM "
                  "\"https://simgrid.org/simgrid.dtd\">\n<platform version=\"4.1\">\n  <!--\n";
  x += "    Written by `sortlast calibrate-network` from " + std::to_string(ranks) +
       " MPI ranks on " + std::to_string(machines.size()) + " machine(s):";
  for (size_t i = 0; i < machines.size(); ++i) x += " node-" + std::to_string(i) + " = " + machines[i];
  x += ".\n    Simulate it with cluster@network=\"exact\"";
  x += " and, when ranks share a machine, cluster@placement=\"round-robin\".\n";
  x += fit_comment("within a machine", local, local_samples);
  if (network) x += fit_comment("between machines", *network, network_samples);
  for (const Series& series : incasts) x += series_comment(series, false);
  for (const Series& series : exchanges) x += series_comment(series, true);
  const double capacity = network ? switching_capacity(exchanges, network->bandwidth_Bps) : 0;
  x += switching_comment(capacity, network ? network->bandwidth_Bps : 0, int(machines.size()));
  x += "  -->\n  <zone id=\"measured\" routing=\"Full\">\n";
  const std::string loop_lat = seconds_text(local.latency_s);
  const std::string loop_bw = bandwidth_text(local.bandwidth_Bps);
  for (size_t i = 0; i < machines.size(); ++i) {
    x += "    <host id=\"node-" + std::to_string(i) + "\" speed=\"" + node.speed + "\" core=\"" +
         node.cores + "\">\n      <prop id=\"role\" value=\"render\"/>\n"
         "      <prop id=\"machine\" value=\"" + machines[i] + "\"/>\n    </host>\n";
  }
  x += "    <host id=\"master\" speed=\"" + master.speed + "\" core=\"" + master.cores +
       "\">\n      <prop id=\"role\" value=\"master\"/>\n    </host>\n";
  for (size_t i = 0; i < machines.size(); ++i) {
    const std::string n = "node-" + std::to_string(i);
    x += "    <link id=\"" + n + "-loopback\" bandwidth=\"" + loop_bw + "\" latency=\"" +
         loop_lat + "\" sharing_policy=\"FATPIPE\"/>\n";
    if (network)
      x += "    <link id=\"" + n + "-link\" bandwidth=\"" + bandwidth_text(network->bandwidth_Bps) +
           "\" latency=\"" + seconds_text(network->latency_s / 2) +
           "\" sharing_policy=\"SPLITDUPLEX\"/>\n";
  }
  if (capacity > 0)
    x += "    <link id=\"switch\" bandwidth=\"" + bandwidth_text(capacity) +
         "\" latency=\"0us\" sharing_policy=\"SHARED\"/>\n";
  x += "    <link id=\"master-loopback\" bandwidth=\"" + loop_bw + "\" latency=\"" + loop_lat +
       "\" sharing_policy=\"FATPIPE\"/>\n";
  x += "    <link id=\"master-link\" bandwidth=\"" + loop_bw + "\" latency=\"" + loop_lat +
       "\" sharing_policy=\"FATPIPE\"/>\n";
  for (size_t i = 0; i < machines.size(); ++i) {
    const std::string n = "node-" + std::to_string(i);
    x += "    <route src=\"" + n + "\" dst=\"" + n + "\"><link_ctn id=\"" + n +
         "-loopback\"/></route>\n";
    for (size_t j = 0; j < machines.size(); ++j)
      if (j != i)
        x += one_way_route(n, "node-" + std::to_string(j),
                           through_switch(capacity > 0, {n + "-link UP",
                                               "node-" + std::to_string(j) + "-link DOWN"}));
  }
  x += "    <route src=\"master\" dst=\"master\"><link_ctn id=\"master-loopback\"/></route>\n";
  x += "    <route src=\"node-0\" dst=\"master\"><link_ctn id=\"master-link\"/></route>\n";
  for (size_t i = 1; i < machines.size(); ++i) {
    const std::string n = "node-" + std::to_string(i);
    x += one_way_route(n, "master",
                       through_switch(capacity > 0,
                                      {n + "-link UP", "node-0-link DOWN", "master-link"}));
    x += one_way_route("master", n,
                       through_switch(capacity > 0,
                                      {"master-link", "node-0-link UP", n + "-link DOWN"}));
  }
  x += "  </zone>\n</platform>\n";
  return x;
}

// Every rank's processor name, on every rank.
std::vector<std::string> processor_names() {
  char name[MPI_MAX_PROCESSOR_NAME] = {};
  int length = 0;
  check_mpi(MPI_Get_processor_name(name, &length), "MPI_Get_processor_name");
  std::vector<char> all(size_t(MPI_MAX_PROCESSOR_NAME) * size_t(world_size()));
  check_mpi(MPI_Allgather(name, MPI_MAX_PROCESSOR_NAME, MPI_CHAR, all.data(),
                          MPI_MAX_PROCESSOR_NAME, MPI_CHAR, MPI_COMM_WORLD),
            "MPI_Allgather");
  std::vector<std::string> names;
  for (int r = 0; r < world_size(); ++r) names.emplace_back(&all[size_t(r) * MPI_MAX_PROCESSOR_NAME]);
  return names;
}

// Median over peers of each size's one-way time (rank 0 only).
std::vector<Sample> measure(const std::vector<int>& peers, const std::vector<size_t>& sizes,
                            int repetitions) {
  std::vector<char> buffer(sizes.back());
  std::vector<Sample> samples;
  for (size_t bytes : sizes) {
    std::vector<double> times;
    for (int peer : peers) {
      sleepy_barrier();
      times.push_back(ping_pong(peer, bytes, repetitions, buffer));
    }
    if (peers.empty()) continue;
    std::sort(times.begin(), times.end());
    samples.push_back({bytes, times[times.size() / 2]});
  }
  return samples;
}

void print_samples(const char* what, const Fit& f, const std::vector<Sample>& samples) {
  std::printf("%s", fit_comment(what, f, samples).c_str());
}

// Every measured time, for tools that fit or simulate them again: pattern ("local",
// "network": one-way ping-pong; "incast": until rank 0 holds every message; "exchange": until
// every member holds every other member's message, `senders` being the members), senders,
// bytes per message, seconds.
std::string samples_csv(const std::vector<Sample>& local, const std::vector<Sample>& network,
                        const std::vector<Series>& incasts,
                        const std::vector<Series>& exchanges) {
  std::string x = "pattern,senders,bytes,seconds\n";
  const auto add = [&](const char* pattern, int senders, const Sample& s) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "%s,%d,%zu,%.9g\n", pattern, senders, s.bytes, s.seconds);
    x += buf;
  };
  for (const Sample& s : local) add("local", 1, s);
  for (const Sample& s : network) add("network", 1, s);
  for (const Series& series : incasts)
    for (const Sample& s : series.samples) add("incast", series.senders, s);
  for (const Series& series : exchanges)
    for (const Sample& s : series.samples) add("exchange", series.senders, s);
  return x;
}

void write_text(const std::string& file, const std::string& text, const char* option) {
  write_file_atomically(file, [&](const std::string& path) {
    std::ofstream out(path);
    out << text;
    if (!out.flush()) throw UserError(SourceLocation{path, 0, option}, "cannot write the file");
  });
  std::printf("wrote        %s\n", file.c_str());
}

// Exchanges among rank 0 and the first 1 .. all of `other` (sizes from 1 KiB), the direct
// send's pattern; a series' `senders` is the number of members.
std::vector<Series> measure_exchanges(const std::vector<int>& other,
                                            const std::vector<size_t>& sizes, int repetitions) {
  std::vector<Series> exchanges;
  for (size_t k = 1; k <= other.size(); ++k) {
    Series series;
    series.senders = int(k + 1);
    std::vector<int> members{0};
    members.insert(members.end(), other.begin(), other.begin() + std::ptrdiff_t(k));
    for (size_t bytes : sizes)
      if (bytes >= 1024) series.samples.push_back({bytes, exchange(members, bytes, repetitions)});
    exchanges.push_back(series);
  }
  return exchanges;
}

// Incasts of 2 .. all of `other` to rank 0 (sizes from 1 KiB), the gather's pattern.
std::vector<Series> measure_incasts(const std::vector<int>& other,
                                          const std::vector<size_t>& sizes, int repetitions) {
  std::vector<Series> incasts;
  for (size_t k = 2; k <= other.size(); ++k) {
    Series series;
    series.senders = int(k);
    const std::vector<int> senders(other.begin(), other.begin() + std::ptrdiff_t(k));
    for (size_t bytes : sizes)
      if (bytes >= 1024) series.samples.push_back({bytes, incast(senders, bytes, repetitions)});
    incasts.push_back(series);
  }
  return incasts;
}

}  // namespace

int calibrate_network_mpi(const NetworkCalibrationSettings& settings) {
  return with_mpi([&] {
    const int rank = world_rank(), size = world_size();
    HostSpec node, master;
    int status = collective_step([&] {
      if (size < 2)
        throw UserError(SourceLocation{"", 0, "calibrate-network"},
                        "needs at least 2 MPI ranks (mpirun -np 2 ...), got 1");
      if (settings.repetitions < 1)
        throw UserError(SourceLocation{"", 0, "--repetitions"},
                        "must be >= 1, got " + std::to_string(settings.repetitions));
      if (settings.max_bytes < 1024 || settings.max_bytes > (size_t(1) << 30))
        throw UserError(SourceLocation{"", 0, "--max-bytes"},
                        "must be in [1024, 2^30], got " + std::to_string(settings.max_bytes));
      if (rank == 0) {
        if (fs::exists(settings.platform_out) && !settings.force)
          throw UserError(SourceLocation{settings.platform_out, 0, "--out"},
                          "exists; pass --force to overwrite it");
        if (!settings.samples_out.empty() && fs::exists(settings.samples_out) && !settings.force)
          throw UserError(SourceLocation{settings.samples_out, 0, "--samples"},
                          "exists; pass --force to overwrite it");
        node = reference_host(settings.reference_platform, "node-0");
        master = reference_host(settings.reference_platform, "master");
      }
    });
    if (status != 0) return status;
    const std::vector<std::string> names = processor_names();
    std::vector<std::string> machines;
    for (const std::string& n : names)
      if (std::find(machines.begin(), machines.end(), n) == machines.end()) machines.push_back(n);
    std::vector<int> same, other;
    for (int r = 1; r < size; ++r) (names[size_t(r)] == names[0] ? same : other).push_back(r);
    const std::vector<size_t> sizes = message_sizes(settings.max_bytes);
    // Every rank takes part in every barrier: each calls measure() for both groups.
    std::vector<Sample> local_samples, network_samples;
    std::vector<Series> incasts, exchanges;
    or_abort([&] {
      local_samples = measure(same, sizes, settings.repetitions);
      network_samples = measure(other, sizes, settings.repetitions);
      // Fewer repetitions: each moves (senders x size) bytes.
      incasts = measure_incasts(other, sizes, std::max(3, settings.repetitions / 5));
      exchanges = measure_exchanges(other, sizes, std::max(3, settings.repetitions / 5));
    });
    return collective_step([&] {
      if (rank != 0) return;
      if (local_samples.empty())
        throw UserError(SourceLocation{"", 0, "calibrate-network"},
                        "every rank runs on a different machine: start two ranks on rank 0's "
                        "machine as well, to measure its shared-memory transfers");
      const Fit local = fit(local_samples);
      print_samples("within a machine", local, local_samples);
      std::optional<Fit> network;
      if (!network_samples.empty()) {
        network = fit(network_samples);
        print_samples("between machines", *network, network_samples);
      }
      for (const Series& series : incasts)
        std::printf("%s", series_comment(series, false).c_str());
      for (const Series& series : exchanges)
        std::printf("%s", series_comment(series, true).c_str());
      if (!settings.samples_out.empty())
        write_text(settings.samples_out,
                   samples_csv(local_samples, network_samples, incasts, exchanges), "--samples");
      write_text(settings.platform_out,
                 platform_text(machines, size, node, master, local, local_samples,
                               network ? &*network : nullptr, network_samples, incasts,
                               exchanges),
                 "--out");
    });
  });
}

}  // namespace sortlast::sim
