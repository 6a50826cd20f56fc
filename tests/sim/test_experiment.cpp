// Experiment files (sim/experiment.h, experiments/README.md "Experiment files"): sweeps expand
// in a fixed order, --set overrides replace values and sweep dimensions, and every mistake is a
// UserError that names file:line (or the --set) and the field.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/experiment.h"
#include "sim/results.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::Contains;

namespace {

using Labels = std::vector<std::pair<std::string, std::string>>;

std::string paper_platform() { return platform_path("paper-cluster-32.xml").string(); }

// An experiment file whose first lines are fixed, so that tests can name lines:
//   1 <?xml?>   2 <experiment>   3 <dataset>   4 <transfer_function>   5 <image>
//   6 <cluster CLUSTER_ATTRS/>   7.. EXTRA (one element per line, as the caller writes it)
std::string experiment_xml(const std::string& cluster_attrs, const std::string& extra = "") {
  return "<?xml version=\"1.0\"?>\n"
         "<experiment name=\"t\">\n"
         "  <dataset generator=\"supernova\" size=\"16\"/>\n"
         "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 1\" half_width=\"0.1\" "
         "opacity=\"0.1\"/>\n"
         "  <image width=\"32\" height=\"24\"/>\n"
         "  <cluster platform=\"" +
         paper_platform() + "\" " + cluster_attrs + "/>\n" + extra + "</experiment>\n";
}

// Loads `text` as t.xml in a fresh directory.
Experiment load_text(const std::string& text, const std::vector<std::string>& overrides = {}) {
  TempFile file("t.xml", text);
  return load_experiment(file.path().string(), overrides);
}

// The message of the UserError that loading `text` throws (fails the test if none).
std::string load_error(const std::string& text, const std::vector<std::string>& overrides = {}) {
  TempFile file("t.xml", text);
  try {
    load_experiment(file.path().string(), overrides);
  } catch (const UserError& e) {
    return e.what();
  }
  FAIL("no UserError for:\n" << text);
  return "";
}

const std::string kThreeDimensions =
    "  <sweep>\n"
    "    <param name=\"cluster@nodes\" values=\"1 2 3\"/>\n"
    "    <param name=\"compositing@compression\" values=\"none lzo\"/>\n"
    "    <param name=\"occlusion@enabled\" values=\"off on\"/>\n"
    "  </sweep>\n";

}  // namespace

TEST_CASE("experiment: the sweep expands in document order, first parameter outermost") {
  const Experiment x = load_text(experiment_xml("nodes=\"32\"", kThreeDimensions));
  CHECK(x.name == "t");
  REQUIRE(x.configurations.size() == 12);
  size_t i = 0;
  for (const int nodes : {1, 2, 3})
    for (const bool lzo : {false, true})
      for (const bool occlusion : {false, true}) {
        const Configuration& c = x.configurations[i++];
        INFO("configuration " << i - 1);
        CHECK(c.cluster.nodes == nodes);
        CHECK(c.compositing.lzo == lzo);
        CHECK(c.occlusion.enabled == occlusion);
        // Default labels: the results column each key sets.
        CHECK(c.labels == Labels{{"nodes", std::to_string(nodes)},
                                 {"compression", lzo ? "lzo" : "none"},
                                 {"occlusion", occlusion ? "on" : "off"}});
        // What is not swept is the same everywhere.
        CHECK(c.scene.width == 32);
        CHECK(c.scene.height == 24);
        CHECK(c.cluster.cores_per_node == 2);
      }
}

TEST_CASE("experiment: defaults, labels and relative files") {
  TempFile file("t.xml", "");
  const fs::path dir = file.path().parent_path();
  fs::copy_file(platform_path("paper-cluster-32.xml"), dir / "cluster.xml");
  std::ofstream(file.path())
      << "<experiment>\n"
         "  <dataset generator=\"supernova\" size=\"16\"/>\n"
         "  <transfer_function name=\"mine\" preset=\"isosurfaces\" centres=\"0.5\" "
         "half_width=\"0.1\" opacity=\"0.2\"/>\n"
         "  <cluster platform=\"cluster.xml\"/>\n"
         "  <sweep><param name=\"render@step\" label=\"step\" values=\"0.5 0.25\"/></sweep>\n"
         "</experiment>\n";
  const Experiment x = load_experiment(file.path().string());
  CHECK(x.name == "t");  // the file's stem
  CHECK(x.path == file.path().string());
  CHECK_FALSE(x.cost_model);
  CHECK(x.paper.empty());
  REQUIRE(x.configurations.size() == 2);
  const Configuration& c = x.configurations[1];
  CHECK(c.labels == Labels{{"step", "0.25"}});
  CHECK(c.scene.step == 0.25);
  CHECK(x.configurations[0].scene.step == 0.5);
  CHECK(c.scene.name == "t");
  CHECK(c.transfer_function_name == "mine");
  CHECK(fs::equivalent(c.cluster.platform, dir / "cluster.xml"));
  CHECK(c.cluster.nodes == 1);
  CHECK(c.cluster.cores_per_node == 2);
  CHECK(c.cluster.network == NetworkModel::Exact);
  CHECK(c.cluster.placement == Placement::OnePerHost);
  CHECK(c.cluster.split_order == kAxesXyz);
  CHECK(c.cluster.where.line == 4);
  CHECK_FALSE(c.compositing.lzo);
  CHECK_FALSE(c.occlusion.enabled);
  CHECK(c.occlusion.threshold == 100);
  CHECK(c.frames.count == 1);
  CHECK(c.frames.azimuth_increment_deg == 0);
  CHECK_FALSE(c.frames.pipelined);
}

TEST_CASE("experiment: every element and attribute is read") {
  TempFile cost("costs.xml", "<cost_model/>");
  const std::string text = experiment_xml(
      "nodes=\"4\" cores_per_node=\"1\" network=\"exact\" placement=\"round-robin\" "
      "split_order=\"zxy\"",
      "  <compositing compression=\"lzo\" algorithm=\"direct-send\"/>\n"
      "  <occlusion enabled=\"on\" threshold=\"7\"/>\n"
      "  <frames count=\"3\" azimuth_increment=\"5\" pipelined=\"on\"/>\n"
      "  <cost_model file=\"" + cost.path().string() + "\"/>\n"
      "  <camera azimuth=\"10\"/>\n  <render step=\"0.3\" marcher=\"scalar\"/>\n"
      "  <shading enabled=\"off\"/>\n");
  const Experiment x = load_text(text);
  REQUIRE(x.configurations.size() == 1);
  const Configuration& c = x.configurations[0];
  CHECK(c.labels.empty());
  CHECK(c.transfer_function_name == "isosurfaces");
  CHECK(c.cluster.nodes == 4);
  CHECK(c.cluster.cores_per_node == 1);
  CHECK(c.cluster.network == NetworkModel::Exact);
  CHECK(c.cluster.placement == Placement::RoundRobin);
  CHECK(c.cluster.split_order == AxisOrder{2, 0, 1});
  CHECK(c.compositing.lzo);
  CHECK(c.compositing.algorithm == "direct-send");
  CHECK(c.scene.renderer.params.marcher == MarcherChoice::Scalar);
  CHECK(c.occlusion.enabled);
  CHECK(c.occlusion.threshold == 7);
  CHECK(c.frames.count == 3);
  CHECK(c.frames.azimuth_increment_deg == 5);
  CHECK(c.frames.pipelined);
  REQUIRE(x.cost_model);
  CHECK(*x.cost_model == cost.path().string());
  CHECK(c.scene.camera.azimuth_deg == 10);
  CHECK(c.scene.step == 0.3);
  CHECK_FALSE(c.scene.renderer.params.shading.enabled);
}

TEST_CASE("experiment: overrides replace values, add attributes and elements, and sweep axes") {
  const std::string text = experiment_xml("nodes=\"32\"", kThreeDimensions);
  SECTION("a swept key becomes one value, keeping its place and label") {
    const Experiment x = load_text(text, {"cluster@nodes=8"});
    REQUIRE(x.configurations.size() == 4);
    for (const Configuration& c : x.configurations) {
      CHECK(c.cluster.nodes == 8);
      REQUIRE(c.labels.size() == 3);
      CHECK(c.labels[0] == std::pair<std::string, std::string>{"nodes", "8"});
    }
    CHECK(x.configurations[3].compositing.lzo);
    CHECK(x.configurations[3].occlusion.enabled);
  }
  SECTION("unswept keys apply to every configuration") {
    // render@step: no <render> (the element is added); image@width: the value is replaced;
    // cluster@cores_per_node: the attribute is added to its element; occlusion@threshold and
    // the swept occlusion@enabled: one added <occlusion> holds both.
    const Experiment x = load_text(
        text, {"render@step=0.25", "image@width=40", "cluster@cores_per_node=1",
               "occlusion@threshold=5"});
    REQUIRE(x.configurations.size() == 12);
    for (const Configuration& c : x.configurations) {
      CHECK(c.scene.step == 0.25);
      CHECK(c.scene.width == 40);
      CHECK(c.scene.height == 24);
      CHECK(c.cluster.cores_per_node == 1);
      CHECK(c.occlusion.threshold == 5);
      CHECK(c.labels.size() == 3);
    }
  }
  SECTION("occlusion@propagation, swept: the label is the results column") {
    const Experiment x = load_text(
        experiment_xml("nodes=\"2\"", "  <occlusion enabled=\"on\"/>\n  <sweep>\n"
                                      "    <param name=\"occlusion@propagation\" "
                                      "values=\"direct tree\"/>\n  </sweep>\n"));
    REQUIRE(x.configurations.size() == 2);
    CHECK(x.configurations[0].occlusion.propagation == SpanPropagation::Direct);
    CHECK(x.configurations[1].occlusion.propagation == SpanPropagation::Tree);
    CHECK(x.configurations[1].labels ==
          std::vector<std::pair<std::string, std::string>>{{"propagation", "tree"}});
    CHECK(load_text(experiment_xml("nodes=\"2\""), {"occlusion@propagation=relay"})
              .configurations.at(0)
              .occlusion.propagation == SpanPropagation::Relay);
  }
  SECTION("occlusion@schedule: visibility by default, occluder-first swept, a bad name located") {
    CHECK(load_text(experiment_xml("nodes=\"2\"")).configurations.at(0).occlusion.schedule ==
          BrickSchedule::Visibility);
    const Experiment x = load_text(
        experiment_xml("nodes=\"2\"", "  <sweep>\n    <param name=\"occlusion@schedule\" "
                                      "values=\"visibility occluder-first "
                                      "occluder-first-behind\"/>\n  </sweep>\n"));
    REQUIRE(x.configurations.size() == 3);
    CHECK(x.configurations[1].occlusion.schedule == BrickSchedule::OccluderFirst);
    CHECK(x.configurations[2].occlusion.schedule == BrickSchedule::OccluderFirstBehind);
    CHECK(x.configurations[1].labels ==
          std::vector<std::pair<std::string, std::string>>{{"schedule", "occluder-first"}});
    const std::string msg =
        load_error(experiment_xml("nodes=\"2\"", "  <occlusion schedule=\"nearest-first\"/>\n"));
    CHECK_THAT(msg, Contains("t.xml:7"));
    CHECK_THAT(msg, Contains("occlusion@schedule"));
    CHECK_THAT(msg, Contains("nearest-first"));
    CHECK_THAT(load_error(experiment_xml("nodes=\"2\""), {"occlusion@schedule=random"}),
               Contains("random"));
  }
  SECTION("an added element, and a value that needs escaping in XML") {
    const Experiment x = load_text(experiment_xml("nodes=\"2\""), {"occlusion@enabled=on"});
    CHECK(x.configurations.at(0).occlusion.enabled);
    const std::string msg = load_error(experiment_xml("nodes=\"2\""), {"cluster@nodes=<\"&'>"});
    CHECK_THAT(msg, Contains("'<\"&'>' is not an integer"));
  }
  SECTION("a path on the command line is taken from the current directory") {
    TempFile other("p.xml", "");
    fs::copy_file(platform_path("paper-cluster-32.xml"), other.path(),
                  fs::copy_options::overwrite_existing);
    const fs::path cwd = fs::current_path();
    fs::current_path(other.path().parent_path());
    Experiment x;
    try {
      x = load_text(text, {"cluster@platform=p.xml"});
    } catch (...) {
      fs::current_path(cwd);
      throw;
    }
    fs::current_path(cwd);
    CHECK(fs::equivalent(x.configurations.at(0).cluster.platform, other.path()));
  }
}

TEST_CASE("experiment: a bad override names the key") {
  const std::string text = experiment_xml("nodes=\"32\"", kThreeDimensions);
  SECTION("unknown key, with the valid ones") {
    const std::string msg = load_error(text, {"cluster@nodez=3"});
    CHECK_THAT(msg, Contains("unknown key 'cluster@nodez'"));
    CHECK_THAT(msg, Contains("valid keys:"));
    CHECK_THAT(msg, Contains("cluster@nodes"));
    CHECK_THAT(msg, Contains("render@step"));
    CHECK_THAT(load_error(text, {"nodes=3"}), Contains("unknown key 'nodes'"));
  }
  SECTION("bad values") {
    CHECK_THAT(load_error(text, {"cluster@nodes=0"}),
               Contains("--set cluster@nodes: value '0': cluster@nodes: must lie in [1,"));
    CHECK_THAT(load_error(text, {"compositing@compression=zip"}),
               Contains("--set compositing@compression: value 'zip'"));
    CHECK_THAT(load_error(text, {"render@step=-1"}), Contains("--set render@step"));
    CHECK_THAT(load_error(text, {"render@step=-1"}), Contains("step must be > 0"));
    CHECK_THAT(load_error(text, {"occlusion@threshold=0"}), Contains("--set occlusion@threshold"));
    CHECK_THAT(load_error(text, {"occlusion@propagation=star"}),
               Contains("--set occlusion@propagation: value 'star'"));
    CHECK_THAT(load_error(text, {"cluster@platform=/no/such/platform.xml"}),
               Contains("/no/such/platform.xml"));
  }
  SECTION("malformed or repeated") {
    CHECK_THAT(load_error(text, {"cluster@nodes"}), Contains("expected key=value"));
    CHECK_THAT(load_error(text, {"=3"}), Contains("expected key=value"));
    CHECK_THAT(load_error(text, {"render@step=1", "render@step=2"}),
               Contains("--set render@step: given twice"));
  }
}

TEST_CASE("experiment: mistakes in the file are reported with file:line and field") {
  struct Case {
    std::string cluster;
    std::string extra;
    std::string expected;  // substring of the message, after "t.xml:"
  };
  const std::vector<Case> cases = {
      {"nodes=\"0\"", "", "t.xml:6: cluster@nodes: must lie in [1, 4096], got 0"},
      {"nodes=\"-2\"", "", "t.xml:6: cluster@nodes: must lie in [1"},
      {"nodes=\"1.5\"", "", "t.xml:6: cluster@nodes: '1.5' is not an integer"},
      {"cores_per_node=\"0\"", "", "t.xml:6: cluster@cores_per_node: must lie in [1"},
      {"network=\"fast\"", "", "t.xml:6: cluster@network"},
      {"placement=\"random\"", "", "t.xml:6: cluster@placement: 'random' is not one of"},
      {"split_order=\"xyx\"", "",
       "t.xml:6: cluster@split_order: must be the three axes x, y, z in some order"},
      {"nodez=\"2\"", "", "t.xml:6: cluster@nodez: unknown or unused attribute 'nodez'"},
      {"", "  <clutser/>\n", "t.xml:7: clutser: unknown or unused element <clutser>"},
      {"", "  <occlusion enabeld=\"on\"/>\n",
       "t.xml:7: occlusion@enabeld: unknown or unused attribute"},
      {"", "  <occlusion threshold=\"0\"/>\n", "t.xml:7: occlusion@threshold: must lie in [1"},
      {"", "  <occlusion threshold=\"-3\"/>\n", "t.xml:7: occlusion@threshold: must lie in [1"},
      {"", "  <occlusion enabled=\"maybe\"/>\n", "t.xml:7: occlusion@enabled: 'maybe' is not"},
      {"", "  <frames count=\"0\"/>\n", "t.xml:7: frames@count: must lie in [1"},
      {"", "  <frames count=\"-1\"/>\n", "t.xml:7: frames@count: must lie in [1"},
      {"", "  <compositing compression=\"zip\"/>\n", "t.xml:7: compositing@compression"},
      {"", "  <cost_model file=\"nowhere.xml\"/>\n",
       "t.xml:7: cost_model@file: cost model file"},
      {"", "  <render step=\"0\"/>\n", "t.xml:7: render@step: step must be > 0"},
      {"", "  <cluster/>\n", "t.xml:7: cluster: element <cluster> may appear only once"},
      // The sweep: each value is checked as the field would check it, at the <param>.
      {"", "  <sweep>\n    <param name=\"cluster@nodes\" values=\"1 0\"/>\n  </sweep>\n",
       "t.xml:8: param@values: value '0' (for cluster@nodes): cluster@nodes: must lie in [1"},
      {"", "  <sweep>\n    <param name=\"compositing@compression\" values=\"lzo zlib\"/>\n"
           "  </sweep>\n",
       "t.xml:8: param@values: value 'zlib' (for compositing@compression)"},
      {"", "  <sweep>\n    <param name=\"frames@count\" values=\"2 0\"/>\n  </sweep>\n",
       "t.xml:8: param@values: value '0'"},
      {"", "  <sweep>\n    <param name=\"cluster@nodez\" values=\"1\"/>\n  </sweep>\n",
       "t.xml:8: param@name: unknown key 'cluster@nodez'; valid keys:"},
      {"", "  <sweep>\n    <param name=\"cluster@nodes\" values=\"1\"/>\n"
           "    <param name=\"cluster@nodes\" values=\"2\"/>\n  </sweep>\n",
       "t.xml:9: param@name: 'cluster@nodes' is already swept (line 8)"},
      {"", "  <sweep>\n    <param name=\"cluster@nodes\" values=\"1 2 1\"/>\n  </sweep>\n",
       "t.xml:8: param@values: value '1' is given twice"},
      {"", "  <sweep>\n    <param name=\"cluster@nodes\" values=\" \"/>\n  </sweep>\n",
       "t.xml:8: param@values: needs at least one value"},
      {"", "  <sweep>\n    <param name=\"cluster@nodes\" valuse=\"1\"/>\n  </sweep>\n",
       "t.xml:8: param@values: required attribute is missing"},
      {"", "  <sweep>\n    <param name=\"transfer_function\" values=\"a\"/>\n  </sweep>\n",
       "t.xml:8: param@name: 'transfer_function' selects one of the <transfer_functions>"},
      {"", "  <sweep>\n    <param name=\"cost_model@file\" values=\"a\"/>\n  </sweep>\n",
       "t.xml:8: param@name: the cost model is one per experiment"},
      // Paper values: conditions are results columns or labels, quantities numeric columns.
      {"", "  <paper source=\"Table 2\">\n    <value procesors=\"64\" quantity=\"speedup\" "
           "value=\"9.5\"/>\n  </paper>\n",
       "t.xml:8: value@procesors: unknown or unused attribute 'procesors'"},
      {"", "  <paper>\n    <value processors=\"64\" quantity=\"speed\" value=\"9.5\"/>\n"
           "  </paper>\n",
       "t.xml:8: value@quantity: 'speed' is not a numeric results column"},
      {"", "  <paper>\n    <value processors=\"64\" quantity=\"compression\" value=\"1\"/>\n"
           "  </paper>\n",
       "t.xml:8: value@quantity: 'compression' is not a numeric"},
      {"", "  <paper>\n    <value processors=\"64\" quantity=\"speedup\"/>\n  </paper>\n",
       "t.xml:8: value@value: required attribute is missing"},
      {"", "  <occlusion enabled=\"on\" propagation=\"star\"/>\n",
       "t.xml:7: occlusion@propagation: "},
  };
  for (const Case& c : cases) {
    INFO(c.expected);
    CHECK_THAT(load_error(experiment_xml(c.cluster, c.extra)), Contains(c.expected));
  }
}

TEST_CASE("experiment: a missing platform file is named with the experiment's line") {
  const std::string text =
      "<experiment>\n  <dataset generator=\"supernova\" size=\"16\"/>\n"
      "  <transfer_function preset=\"head-tents\"/>\n"
      "  <cluster platform=\"../platforms/no-such-cluster.xml\" nodes=\"2\"/>\n</experiment>\n";
  const std::string msg = load_error(text);
  CHECK_THAT(msg, Contains("t.xml:4: cluster@platform: platform file '"));
  CHECK_THAT(msg, Contains("platforms/no-such-cluster.xml' does not exist"));
  CHECK_THAT(load_error("<experiment>\n  <dataset generator=\"supernova\"/>\n"
                        "  <transfer_function preset=\"head-tents\"/>\n</experiment>\n"),
             Contains("t.xml:1: experiment: missing required element <cluster>"));
  CHECK_THAT(load_error("<scene/>\n"), Contains("root element is <scene>, expected <experiment>"));
  CHECK_THAT(load_error("<experiment>\n  <dataset\n</experiment>\n"), Contains("malformed XML"));
  CHECK_THROWS_WITH(load_experiment("/no/such/experiment.xml"),
                    Contains("/no/such/experiment.xml: cannot open file"));
}

TEST_CASE("experiment: a value is checked together with the others, at the right line") {
  // Each value is valid alone; one combination is not. The camera element spans lines 7-8 and
  // gets an attribute it did not have: the message still names line 7.
  const std::string extra =
      "  <camera projection=\"orthographic\"\n"
      "          azimuth=\"0\"/>\n"
      "  <sweep>\n"
      "    <param name=\"camera@projection\" values=\"orthographic perspective\"/>\n"
      "    <param name=\"camera@fov\" values=\"200\"/>\n"
      "  </sweep>\n"
      "  <frames count=\"2\"/>\n";
  const std::string msg = load_error(experiment_xml("", extra));
  CHECK_THAT(msg, Contains("configuration camera@projection=perspective, camera@fov=200"));
  CHECK_THAT(msg, Contains("t.xml:7: camera@fov: view angle must lie in (0, 180)"));
  // A conflicting value reports what it conflicts with, at its <param>.
  const std::string eye =
      "  <camera eye=\"0 -500 0\"/>\n"
      "  <sweep><param name=\"camera@azimuth\" values=\"30\"/></sweep>\n";
  CHECK_THAT(load_error(experiment_xml("", eye)),
             Contains("t.xml:8: param@values: value '30' (for camera@azimuth): camera@eye: give "
                      "either eye"));
}

TEST_CASE("experiment: named transfer functions are swept and selected by name") {
  const std::string text =
      "<experiment name=\"tf\">\n"
      "  <dataset generator=\"supernova\" size=\"16\"/>\n"
      "  <transfer_functions>\n"
      "    <transfer_function name=\"tf8\" preset=\"isosurfaces\" centres=\"0.5 0.8\" "
      "half_width=\"0.06\" opacity=\"0.08\"/>\n"
      "    <transfer_function name=\"tf15\" preset=\"isosurfaces\" centres=\"0.5 0.8\" "
      "half_width=\"0.06\" opacity=\"0.15\"/>\n"
      "  </transfer_functions>\n"
      "  <cluster platform=\"" + paper_platform() + "\"/>\n"
      "  SWEEP\n"
      "</experiment>\n";
  auto with_sweep = [&](const std::string& sweep) {
    std::string t = text;
    t.replace(t.find("SWEEP"), 5, sweep);
    return t;
  };
  auto peak = [](const Configuration& c) {
    float a = 0;
    for (const TfPoint& p : c.scene.transfer_function.points()) a = std::max(a, p.a);
    return a;
  };
  const std::string sweep =
      "<sweep><param name=\"transfer_function\" values=\"tf15 tf8\"/>"
      "<param name=\"cluster@nodes\" values=\"1 2\"/></sweep>";
  const Experiment x = load_text(with_sweep(sweep));
  REQUIRE(x.configurations.size() == 4);
  CHECK(x.configurations[0].transfer_function_name == "tf15");
  CHECK(peak(x.configurations[0]) == 0.15f);
  CHECK(x.configurations[0].scene.transfer_function_where.line == 5);
  CHECK(x.configurations[2].transfer_function_name == "tf8");
  CHECK(peak(x.configurations[2]) == 0.08f);
  CHECK(x.configurations[2].scene.transfer_function_where.line == 4);
  CHECK(x.configurations[3].labels == Labels{{"transfer_function", "tf8"}, {"nodes", "2"}});

  // Without a sweep the first entry is used; --set picks another, or replaces the sweep.
  CHECK(load_text(with_sweep("")).configurations.at(0).transfer_function_name == "tf8");
  CHECK(load_text(with_sweep(""), {"transfer_function=tf15"}).configurations.at(0)
            .transfer_function_name == "tf15");
  const Experiment one = load_text(with_sweep(sweep), {"transfer_function=tf8"});
  REQUIRE(one.configurations.size() == 2);
  CHECK(one.configurations[1].transfer_function_name == "tf8");

  CHECK_THAT(load_error(with_sweep("<sweep><param name=\"transfer_function\" values=\"tf8 "
                                   "tf20\"/></sweep>")),
             Contains("t.xml:8: param@values: no transfer function named 'tf20' in "
                      "<transfer_functions> (names: tf8, tf15)"));
  CHECK_THAT(load_error(with_sweep(""), {"transfer_function=tf3"}),
             Contains("--set transfer_function: no transfer function named 'tf3'"));
  CHECK_THAT(load_error(with_sweep(""), {"transfer_function@opacity=0.3"}),
             Contains("pick one with the key 'transfer_function'"));
  CHECK_THAT(load_error(with_sweep("<transfer_function preset=\"head-tents\"/>")),
             Contains("t.xml:3: transfer_functions: give either one <transfer_function> or a "
                      "<transfer_functions> set, not both"));
  std::string duplicate = with_sweep("");
  duplicate.replace(duplicate.find("tf15"), 4, "tf8");
  CHECK_THAT(load_error(duplicate),
             Contains("t.xml:5: transfer_function@name: transfer function 'tf8' is already "
                      "defined (line 4)"));
  std::string unnamed = with_sweep("");
  unnamed.replace(unnamed.find("name=\"tf15\" "), 12, "");
  CHECK_THAT(load_error(unnamed), Contains("t.xml:5: transfer_function@name: required attribute"));
  std::string bad = with_sweep("");
  bad.replace(bad.find("0.15"), 4, "1.5");
  CHECK_THAT(load_error(bad), Contains("t.xml:5: transfer_function@preset: isosurfaces opacity"));
}

TEST_CASE("experiment: paper values keep their conditions") {
  const std::string extra =
      kThreeDimensions +
      "  <paper source=\"Table 2\">\n"
      "    <value processors=\"64\" compression=\"lzo\" occlusion=\"off\" quantity=\"speedup\" "
      "value=\"9.5\"/>\n"
      "    <value nodes=\"1\" quantity=\"frame_time_s\" value=\"2.14\" source=\"Section 4\"/>\n"
      "  </paper>\n"
      "  <paper><value quantity=\"bytes_sent\" value=\"1e6\"/></paper>\n";
  const Experiment x = load_text(experiment_xml("", extra));
  REQUIRE(x.paper.size() == 3);
  CHECK(x.paper[0].source == "Table 2");
  CHECK(x.paper[0].quantity == "speedup");
  CHECK(x.paper[0].value == 9.5);
  const std::map<std::string, std::string> table2 = {
      {"processors", "64"}, {"compression", "lzo"}, {"occlusion", "off"}};
  CHECK(x.paper[0].match == table2);
  CHECK(x.paper[1].source == "Section 4");
  CHECK(x.paper[1].match == std::map<std::string, std::string>{{"nodes", "1"}});
  CHECK(x.paper[2].source == "paper");
  CHECK(x.paper[2].match.empty());
  // A label that is not a results column may be a condition too.
  const std::string labelled =
      "  <sweep><param name=\"render@step\" label=\"step\" values=\"0.5 0.25\"/></sweep>\n"
      "  <paper><value step=\"0.25\" quantity=\"speedup\" value=\"2\"/></paper>\n";
  CHECK(load_text(experiment_xml("", labelled)).paper.at(0).match ==
        std::map<std::string, std::string>{{"step", "0.25"}});
}

TEST_CASE("experiment: the shipped experiments load") {
  const fs::path dir = fs::path(SORTLAST_SOURCE_DIR) / "experiments";
  int files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".xml") continue;
    INFO(entry.path());
    const Experiment x = load_experiment(entry.path().string());
    CHECK_FALSE(x.configurations.empty());
    ++files;
  }
  CHECK(files >= 2);

  // The default (bash bootstrap.sh run): what its comment and the READMEs say, and bone
  // opaque enough for occlusion to show (0.9 per mm from 1200 HU).
  const Experiment d = load_experiment((dir / "default.xml").string());
  REQUIRE(d.configurations.size() == 24);
  CHECK(d.configurations[0].scene.dataset.name == "head-ct");
  CHECK(d.configurations[0].scene.width == 256);
  CHECK(d.configurations[0].scene.height == 192);
  CHECK(d.configurations[0].cluster.nodes == 1);
  CHECK_FALSE(d.configurations[0].compositing.lzo);
  CHECK_FALSE(d.configurations[0].occlusion.enabled);
  CHECK(d.configurations[23].cluster.nodes == 32);
  CHECK(d.configurations[23].compositing.lzo);
  CHECK(d.configurations[23].occlusion.enabled);
  const TfPoint& bone = d.configurations[0].scene.transfer_function.points().back();
  CHECK(bone.value >= 1200);
  CHECK(bone.a >= 0.9f);

  const Experiment s = load_experiment((dir / "smoke.xml").string());
  REQUIRE(s.configurations.size() == 6);
  for (const Configuration& c : s.configurations) {
    CHECK(c.scene.dataset.generator == "supernova");
    REQUIRE(c.scene.dataset.size);
    CHECK((*c.scene.dataset.size)[0] == 48);
    CHECK(c.scene.width == 64);
    CHECK(c.scene.height == 48);
  }
  CHECK(s.configurations[5].cluster.nodes == 3);
  CHECK(s.configurations[5].compositing.lzo);
}

TEST_CASE("experiment: an unknown compositing algorithm is refused at its line") {
  const std::string message =
      load_error(experiment_xml("nodes=\"2\"", "  <compositing algorithm=\"no-such\"/>\n"));
  CHECK_THAT(message, Catch::Matchers::Contains("t.xml:7"));
  CHECK_THAT(message, Catch::Matchers::Contains("no-such"));
  CHECK_THAT(message, Catch::Matchers::Contains("direct-send"));
  // And as an override, with the marcher settable the same way.
  const Experiment x = load_text(experiment_xml("nodes=\"2\""),
                                 {"compositing@algorithm=direct-send", "render@marcher=scalar"});
  CHECK(x.configurations.at(0).scene.renderer.params.marcher == MarcherChoice::Scalar);
  CHECK_THAT(load_error(experiment_xml("nodes=\"2\""), {"compositing@algorithm=trie"}),
             Catch::Matchers::Contains("trie"));
}

TEST_CASE("experiment: radix-k's factors and the encoding are read, bad ones refused at "
          "their line") {
  const Experiment x = load_text(experiment_xml(
      "nodes=\"32\"", "  <compositing algorithm=\"radix-k\" k=\"4 2 4\" encoding=\"rle\"/>\n"));
  const Configuration& c = x.configurations.at(0);
  CHECK(c.compositing.algorithm == "radix-k");
  CHECK(c.compositing.radix_k == std::vector<int>{4, 2, 4});
  CHECK(c.compositing.k_where.line == 7);
  CHECK(c.compositing.encoding() == FragmentEncoding::Rle);
  CHECK(configuration_row(c, 1, 32, 24).algorithm == "radix-k 4x2x4");
  CHECK(configuration_row(c, 1, 32, 24).compression == "rle");
  for (const char* bad : {"1", "x", "4 2.5", ""}) {
    INFO("k=\"" << bad << "\"");
    const std::string message = load_error(experiment_xml(
        "nodes=\"8\"", std::string("  <compositing algorithm=\"radix-k\" k=\"") + bad + "\"/>\n"));
    CHECK_THAT(message, Catch::Matchers::Contains("t.xml:7") &&
                            Catch::Matchers::Contains("compositing@k"));
  }
  CHECK_THAT(load_error(experiment_xml("nodes=\"8\"",
                                       "  <compositing compression=\"lzo\" encoding=\"rle\"/>\n")),
             Catch::Matchers::Contains("t.xml:7") && Catch::Matchers::Contains("exclude"));
  // Settable and sweepable: a comma holds a list in one sweep value.
  const Experiment s = load_text(
      experiment_xml("nodes=\"16\"", "  <compositing algorithm=\"radix-k\"/>\n"
                                     "  <sweep><param name=\"compositing@k\" values=\"8 4,2,2\"/>"
                                     "</sweep>\n"),
      {"compositing@encoding=lzo"});
  REQUIRE(s.configurations.size() == 2);
  CHECK(s.configurations[0].compositing.radix_k == std::vector<int>{8});
  CHECK(s.configurations[1].compositing.radix_k == std::vector<int>{4, 2, 2});
  CHECK(s.configurations[1].compositing.lzo);
  CHECK(configuration_row(s.configurations[1], 1, 32, 24).algorithm == "radix-k 4x2x2");
  // A list whose product exceeds the node count: at its line once the nodes are known.
  const Experiment big = load_text(
      experiment_xml("nodes=\"4\"", "  <compositing algorithm=\"radix-k\" k=\"4 4\"/>\n"));
  CHECK_THROWS_WITH(configuration_row(big.configurations.at(0), 1, 32, 24),
                    Catch::Matchers::Contains("t.xml:7") && Catch::Matchers::Contains("16"));
  // ... and at the --set or <param> that gave it, not at the <compositing> line.
  const Experiment set = load_text(experiment_xml("nodes=\"4\"",
                                                  "  <compositing algorithm=\"radix-k\"/>\n"),
                                   {"compositing@k=4 4"});
  CHECK_THROWS_WITH(configuration_row(set.configurations.at(0), 1, 32, 24),
                    Catch::Matchers::Contains("--set compositing@k") &&
                        !Catch::Matchers::Contains("t.xml"));
  const Experiment swept = load_text(experiment_xml(
      "nodes=\"4\"", "  <compositing algorithm=\"radix-k\"/>\n"
                     "  <sweep><param name=\"compositing@k\" values=\"2 4,4\"/></sweep>\n"));
  CHECK_NOTHROW(configuration_row(swept.configurations.at(0), 1, 32, 24));
  CHECK_THROWS_WITH(configuration_row(swept.configurations.at(1), 1, 32, 24),
                    Catch::Matchers::Contains("t.xml:8"));
  // auto picks its own factors: the row names its choice once the backend has planned.
  const Experiment planned = load_text(experiment_xml("nodes=\"4\"", ""),
                                       {"compositing@algorithm=auto"});
  const ResultRow row = configuration_row(planned.configurations.at(0), 1, 32, 24);
  CHECK(row.algorithm == "auto");
  CHECK(row.planner == "auto");
}

TEST_CASE("experiment: --set dataset@file over a generator replaces it, contradictions refused") {
  // experiment_xml's dataset is <dataset generator="supernova" size="16"/> (line 3).
  const std::string text = experiment_xml("nodes=\"2\"");
  const Experiment x = load_text(text, {"dataset@file=/data/nova.raw", "dataset@format=raw",
                                        "dataset@dims=864x864x864", "dataset@type=float32",
                                        "dataset@window=0 2"});
  REQUIRE(x.configurations.size() == 1);
  const DatasetSpec& d = x.configurations[0].scene.dataset;
  CHECK(d.kind == DatasetSpec::Kind::File);
  CHECK(d.file == "/data/nova.raw");
  CHECK(d.dims == Index3{864, 864, 864});
  CHECK_FALSE(d.size);  // the generator's size= went with it
  CHECK(d.window->hi == 2.0);
  // A sweep over the way is written in as --set is; a value of the same way keeps its keys.
  const Experiment s = load_text(
      experiment_xml("nodes=\"2\"", "  <sweep><param name=\"dataset@generator\" "
                                    "values=\"beetle supernova\"/></sweep>\n"),
      {"dataset@seed=3"});
  REQUIRE(s.configurations.size() == 2);
  CHECK(s.configurations[0].scene.dataset.generator == "beetle");
  CHECK(s.configurations[0].scene.dataset.seed == 3);
  CHECK((*s.configurations[1].scene.dataset.size)[0] == 16);
  // Two ways at once, and a key of the way that was replaced, name both --set.
  CHECK_THAT(load_error(text, {"dataset@file=/x.dat", "dataset@name=head-ct"}),
             Contains("--set dataset@name: dataset@name and dataset@file (<command line>: "
                      "--set dataset@file) both say what the dataset is"));
  CHECK_THAT(load_error(text, {"dataset@size=64", "dataset@file=/x.dat"}),
             Contains("--set dataset@size: dataset@size applies only to a dataset given by "
                      "generator=, and dataset@file"));
  // Without a way set, a file's key on a generator is the old error, at its --set.
  CHECK_THAT(load_error(text, {"dataset@dims=8x8x8"}),
             Contains("--set dataset@dims: value '8x8x8'"));
}
