#include "sim/platform.h"

#include <simgrid/Exception.hpp>
#include <simgrid/s4u/Engine.hpp>
#include <simgrid/s4u/Host.hpp>
#include <simgrid/s4u/Link.hpp>
#include <simgrid/s4u/NetZone.hpp>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <map>
#include <pugixml.hpp>
#include <set>
#include <sstream>
#include <system_error>

namespace sortlast::sim {

namespace {

constexpr std::string_view kRenderPrefix = "node-";
constexpr std::string_view kMasterName = "master";

SourceLocation at_file(const std::filesystem::path& file, std::string field = {}) {
  return SourceLocation{file.string(), 0, std::move(field)};
}

// "node-<digits>" -> index; nullopt for any other name (including "node-01": one spelling per
// index, so that a name always says which node it is).
std::optional<std::size_t> render_index(const std::string& name) {
  if (!name.starts_with(kRenderPrefix)) return std::nullopt;
  const std::string_view digits = std::string_view(name).substr(kRenderPrefix.size());
  if (digits.empty() || (digits.size() > 1 && digits.front() == '0')) return std::nullopt;
  std::size_t index = 0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), index);
  if (ec != std::errc() || end != digits.data() + digits.size()) return std::nullopt;
  return index;
}

// A host whose local messages would cross a NIC link would make every "send to myself" cost a
// network transfer (SimGrid's <cluster> without loopback_bw does exactly that).
void check_loopback(const Platform& platform, simgrid::s4u::Host* host) {
  std::vector<simgrid::s4u::Link*> links;
  double latency = 0;
  host->route_to(host, links, &latency);
  if (links.size() != 1)
    throw UserError(at_file(platform.file, host->get_name()),
                    "a host needs a loopback route of exactly one link (a <cluster> needs "
                    "loopback_bw and loopback_lat; a zone needs <route src=dst>), found " +
                        std::to_string(links.size()) + " links");
}

// SimGrid's radical syntax, "0-31" or "0-3,8,10-12", as numbers; nullopt if it is not that.
std::optional<std::vector<std::size_t>> parse_radical(const std::string& text) {
  std::vector<std::size_t> numbers;
  std::istringstream parts(text);
  for (std::string part; std::getline(parts, part, ',');) {
    std::size_t first = 0, last = 0;
    const char* end = part.data() + part.size();
    auto [p, ec] = std::from_chars(part.data(), end, first);
    if (ec != std::errc()) return std::nullopt;
    last = first;
    if (p != end && *p == '-') {
      const auto [q, ec2] = std::from_chars(p + 1, end, last);
      if (ec2 != std::errc() || q != end || last < first) return std::nullopt;
    } else if (p != end) {
      return std::nullopt;
    }
    for (std::size_t i = first; i <= last; ++i) numbers.push_back(i);
  }
  return numbers;
}

}  // namespace

std::optional<std::size_t> count_render_hosts(const std::filesystem::path& file) {
  pugi::xml_document doc;
  if (!doc.load_file(file.c_str())) return std::nullopt;
  std::set<std::size_t> indices;
  for (const pugi::xpath_node& n : doc.select_nodes("//host[@id]"))
    if (const auto index = render_index(n.node().attribute("id").value())) indices.insert(*index);
  for (const pugi::xpath_node& n : doc.select_nodes("//cluster")) {
    const pugi::xml_node c = n.node();
    const auto radicals = parse_radical(c.attribute("radical").value());
    if (!radicals) return std::nullopt;
    const std::string prefix = c.attribute("prefix").value();
    const std::string suffix = c.attribute("suffix").value();
    for (const std::size_t r : *radicals)
      if (const auto index = render_index(prefix + std::to_string(r) + suffix))
        indices.insert(*index);
  }
  std::size_t count = 0;  // node-0 .. node-<count-1> without a gap, as load_platform requires
  while (indices.count(count)) ++count;
  return count;
}

std::string to_string(NetworkModel model) {
  switch (model) {
    case NetworkModel::Lv08:
      return "LV08";
    case NetworkModel::Exact:
      return "exact";
    case NetworkModel::Cm02:
      return "CM02";
  }
  SL_CHECK(false);
  return {};
}

NetworkModel parse_network_model(std::string_view name, const SourceLocation& where) {
  if (name == "LV08" || name == "lv08") return NetworkModel::Lv08;
  if (name == "exact") return NetworkModel::Exact;
  if (name == "CM02" || name == "cm02") return NetworkModel::Cm02;
  throw UserError(where, "unknown network model '" + std::string(name) +
                             "' (expected LV08, CM02, or exact = CM02 without TCP window nor "
                             "cross traffic)");
}

void select_network_model(NetworkModel model) {
  if (!simgrid::s4u::Engine::has_instance())
    throw InternalError("select_network_model: create the simgrid::s4u::Engine first");
  if (simgrid::s4u::Engine::get_instance()->get_host_count() != 0)
    throw InternalError("select_network_model: the platform is already loaded; SimGrid builds "
                        "the network model while loading it");
  switch (model) {
    case NetworkModel::Lv08:
      simgrid::s4u::Engine::set_config("network/model:LV08");
      break;
    case NetworkModel::Exact:
      simgrid::s4u::Engine::set_config("network/model:CM02");
      // Without these, CM02 still caps a flow at TCP-gamma / (2 x latency) and loads the
      // reverse route with 5 % of the flow: neither is in "latency + bytes / bandwidth".
      simgrid::s4u::Engine::set_config("network/TCP-gamma:0");
      simgrid::s4u::Engine::set_config("network/crosstraffic:0");
      break;
    case NetworkModel::Cm02:
      // SimGrid's own CM02 defaults (factors 1, window bound and cross traffic on): set them
      // all, since an earlier Engine of this process may have changed them.
      simgrid::s4u::Engine::set_config("network/model:CM02");
      simgrid::s4u::Engine::set_config("network/TCP-gamma:4194304");
      simgrid::s4u::Engine::set_config("network/crosstraffic:1");
      break;
  }
}

Platform load_platform(simgrid::s4u::Engine& engine, const std::filesystem::path& file) {
  Platform platform;
  platform.file = file;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw UserError(at_file(file), "no such platform file (the platforms/ directory of the "
                                   "source tree has the shipped ones)");
  try {
    engine.load_platform(file.string());
  } catch (const simgrid::ParseError& e) {
    // SimGrid's message already gives "file:line".
    throw UserError(std::string("invalid platform: ") + e.what());
  } catch (const std::exception& e) {
    throw UserError(at_file(file), std::string("invalid platform: ") + e.what());
  }

  std::map<std::size_t, simgrid::s4u::Host*> by_index;  // sorted by node index
  for (simgrid::s4u::Host* host : engine.get_all_hosts()) {
    if (host->get_name() == kMasterName) {
      platform.master = host;
    } else if (const auto index = render_index(host->get_name())) {
      by_index.emplace(*index, host);
    } else {
      throw UserError(at_file(file, host->get_name()),
                      "host name is neither \"master\" nor \"node-<i>\" (see platforms/README.md)");
    }
  }
  if (platform.master == nullptr)
    throw UserError(at_file(file), "no host named \"master\" (it gathers the final image)");
  if (by_index.empty()) throw UserError(at_file(file), "no render host \"node-0\"");
  for (const auto& [index, host] : by_index) {
    if (index != platform.render_hosts.size())
      throw UserError(at_file(file), "render hosts must be node-0 .. node-<n-1> without gaps, "
                                     "but node-" + std::to_string(platform.render_hosts.size()) +
                                         " is missing");
    platform.render_hosts.push_back(host);
  }
  for (simgrid::s4u::Host* host : platform.render_hosts) check_loopback(platform, host);
  check_loopback(platform, platform.master);
  return platform;
}

void require_render_hosts(const Platform& platform, std::size_t count) {
  if (platform.render_hosts.size() < count)
    throw UserError(at_file(platform.file),
                    "the run needs " + std::to_string(count) + " render hosts but the platform "
                    "has " + std::to_string(platform.render_hosts.size()) +
                        " (node-0 .. node-" + std::to_string(platform.render_hosts.size() - 1) +
                        "); use a larger platform or place several nodes per host");
}

std::vector<simgrid::s4u::Host*> place_nodes(const Platform& platform, std::size_t count,
                                             Placement placement) {
  if (count == 0) throw UserError(at_file(platform.file), "cannot place 0 nodes");
  SL_CHECK(!platform.render_hosts.empty());
  if (placement == Placement::OnePerHost) require_render_hosts(platform, count);
  std::vector<simgrid::s4u::Host*> hosts(count);
  for (std::size_t i = 0; i < count; ++i)
    hosts[i] = platform.render_hosts[i % platform.render_hosts.size()];
  return hosts;
}

std::optional<std::string> host_property(const simgrid::s4u::Host& host, const std::string& key) {
  if (const char* value = host.get_property(key)) return std::string(value);
  // Stop at the root explicitly: in SimGrid 3.32 the root's get_parent() is not a null pointer
  // but a dereference of one.
  const simgrid::s4u::NetZone* root = simgrid::s4u::Engine::get_instance()->get_netzone_root();
  for (const simgrid::s4u::NetZone* zone = host.get_englobing_zone(); zone != nullptr;
       zone = zone == root ? nullptr : zone->get_parent()) {
    if (const char* value = zone->get_property(key)) return std::string(value);
  }
  return std::nullopt;
}

double host_property_number(const Platform& platform, const simgrid::s4u::Host& host,
                            const std::string& key) {
  const SourceLocation where = at_file(platform.file, host.get_name() + " property " + key);
  const std::optional<std::string> text = host_property(host, key);
  if (!text) throw UserError(where, "missing");
  // strtod, not from_chars: it accepts the exponent forms ("1e9") people write in XML.
  char* end = nullptr;
  const double value = std::strtod(text->c_str(), &end);
  if (text->empty() || end != text->c_str() + text->size() || !std::isfinite(value))
    throw UserError(where, "'" + *text + "' is not a number");
  return value;
}

}  // namespace sortlast::sim
