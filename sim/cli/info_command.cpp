// `sortlast info DATASET [key=value ...] [--brick-size N] [--gradient ENCODING]`: loads a dataset
// the way a render would and prints what it is and what rendering it costs: dims, type, spacing,
// value range, window, bricks at the brick size, the memory all bricks need with that gradient
// encoding (render@gradient), and the load time. For a
// generator, whose voxels are only made when bricks are built, it also measures the generation
// rate on a slab through the centre.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/data/generators/procedural.h"
#include "sim/cli/commands.h"

namespace sortlast::cli {

namespace {

struct InfoOptions {
  std::string dataset;
  std::vector<std::string> options;
  int brick_size = 32;
  std::string gradient = "float32";
};

void run_info(const InfoOptions& o) {
  const DatasetSpec spec = dataset_from_options(o.dataset, o.options);
  const auto t0 = std::chrono::steady_clock::now();
  const std::unique_ptr<VolumeSource> source = open_dataset(spec);
  const double load = seconds_since(t0);
  const GradientEncoding gradient =
      parse_gradient_encoding(o.gradient, SourceLocation{"<command line>", 0, "--gradient"});
  std::fputs(describe_dataset(*source, o.brick_size, gradient).c_str(), stdout);
  if (dynamic_cast<const ProceduralSource*>(source.get())) {
    // Time a slab through the centre (the shell, the body), about 2 M voxels: one core.
    const VolumeInfo& info = source->info();
    const int64_t plane = info.dims[0] * info.dims[1];
    const int64_t thick = std::clamp<int64_t>(2000000 / plane, 1, info.dims[2]);
    Box3i box{{0, 0, (info.dims[2] - thick) / 2}, {info.dims[0], info.dims[1], 0}};
    box.hi[2] = box.lo[2] + thick;
    std::vector<float> values(size_t(box.count()));
    const auto t1 = std::chrono::steady_clock::now();
    source->read_normalised(box, values.data());
    const double gen = seconds_since(t1);
    const double bytes = double(box.count()) * double(scalar_size(info.type));
    std::printf("load time    %.3f s (procedural: voxels are generated as bricks are built; "
                "%.1f MB/s of %s per core, measured on a %lldx%lldx%lld slab through the "
                "centre)\n",
                load, gen > 0 ? bytes / gen / 1e6 : 0.0, to_string(info.type).c_str(),
                (long long)box.extent(0), (long long)box.extent(1), (long long)box.extent(2));
  } else {
    std::printf("load time    %.3f s\n", load);
  }
}

}  // namespace

void add_info_command(CLI::App& app) {
  auto options = std::make_shared<InfoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "info", "Describe a dataset: dims, type, spacing, value range, window, bricks, the memory "
              "a render needs, load time");
  cmd->add_option("dataset", options->dataset,
                  "head-ct, head-ct-256, supernova, beetle, or a file (.raw .nrrd .nhdr .nii "
                  ".nii.gz .dat .inv3)")
      ->required();
  cmd->add_option("options", options->options,
                  "key=value dataset options, the keys of <dataset>: format dims type endian "
                  "header spacing size seed octaves fill window resample allow_nonfinite");
  cmd->add_option("--brick-size", options->brick_size, "brick edge in voxels (default 32)")
      ->check(CLI::Range(1, 1 << 16));
  cmd->add_option("--gradient", options->gradient,
                  "gradient encoding of the bricks: float32 (default), int16, octahedral16 "
                  "(render@gradient)")
      ->check(CLI::IsMember({"float32", "int16", "octahedral16"}));
  cmd->callback([options] { run_info(*options); });
}

}  // namespace sortlast::cli
