// Datasets: format round trips, the Debian cranium, the procedural generators, and the errors
// for bad input. Temporary files live in a fresh folder under the system temp dir.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include <zlib.h>

#include "kernel/data/dataset.h"
#include "kernel/data/generators/beetle.h"
#include "kernel/data/generators/supernova.h"
#include "kernel/data/io/dat.h"
#include "kernel/data/io/inv3.h"
#include "kernel/data/io/nifti.h"
#include "kernel/data/io/nrrd.h"
#include "kernel/data/io/raw.h"
#include "kernel/render/brick.h"
#include "kernel/util/xml.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using test::TempDir;
namespace fs = std::filesystem;

namespace {

// A small volume of the given type with distinctive values (negative ones for int16, fractions
// for float32), odd dims so axis mix-ups show.
std::unique_ptr<Volume> make_volume(ScalarType type, Index3 dims = {7, 5, 3}) {
  VolumeInfo info;
  info.dims = dims;
  info.spacing = {0.5, 1.25, 2.0};
  info.type = type;
  const int64_t n = info.voxel_count();
  std::vector<std::byte> bytes(size_t(n) * scalar_size(type));
  for (int64_t i = 0; i < n; ++i) {
    const int64_t v = (i * 37 + 11) % 251;
    switch (type) {
      case ScalarType::UInt8: reinterpret_cast<uint8_t*>(bytes.data())[i] = uint8_t(v); break;
      case ScalarType::UInt16: reinterpret_cast<uint16_t*>(bytes.data())[i] = uint16_t(v * 251 + 3); break;
      case ScalarType::Int16: reinterpret_cast<int16_t*>(bytes.data())[i] = int16_t(v * 100 - 12000); break;
      case ScalarType::Float32: reinterpret_cast<float*>(bytes.data())[i] = float(v) * 0.37f - 20.0f; break;
    }
  }
  return std::make_unique<Volume>(info, std::move(bytes));
}

void require_same(const VolumeData& got, const Volume& want) {
  REQUIRE(got.info.dims == want.info().dims);
  REQUIRE(got.info.type == want.info().type);
  for (int a = 0; a < 3; ++a) REQUIRE(got.info.spacing[a] == Approx(want.info().spacing[a]).epsilon(1e-6));
  REQUIRE(got.bytes.size() == want.byte_size());
  REQUIRE(std::memcmp(got.bytes.data(), want.bytes(), want.byte_size()) == 0);
}

const std::vector<ScalarType> kTypes = {ScalarType::UInt8, ScalarType::UInt16, ScalarType::Int16,
                                        ScalarType::Float32};

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const UserError& e) {
    return e.what();
  }
  return "(no error)";
}

// A minimal ustar archive, gzip-compressed: enough to build small InVesalius projects.
void write_tar_gz(const std::string& path, const std::vector<std::pair<std::string, std::string>>& files) {
  std::string tar;
  for (const auto& [name, data] : files) {
    std::string h(512, '\0');
    auto put = [&h](size_t off, const std::string& s) { h.replace(off, s.size(), s); };
    auto octal = [](uint64_t v, int width) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%0*llo", width - 1, (unsigned long long)v);
      return std::string(buf);
    };
    put(0, "tmpdir/" + name);
    put(100, octal(0644, 8));
    put(108, octal(0, 8));
    put(116, octal(0, 8));
    put(124, octal(data.size(), 12));
    put(136, octal(0, 12));
    put(148, "        ");
    put(156, "0");
    put(257, std::string("ustar\0" "00", 8));
    unsigned sum = 0;
    for (char ch : h) sum += static_cast<unsigned char>(ch);
    put(148, octal(sum, 7));
    tar += h + data + std::string((512 - data.size() % 512) % 512, '\0');
  }
  tar += std::string(1024, '\0');
  gzFile f = gzopen(path.c_str(), "wb");
  gzwrite(f, tar.data(), unsigned(tar.size()));
  gzclose(f);
}

std::string inv3_plist(const std::string& shape, const std::string& dtype) {
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<plist version=\"1.0\"><dict>"
         "<key>matrix</key><dict><key>dtype</key><string>" + dtype + "</string>"
         "<key>filename</key><string>matrix.dat</string><key>shape</key><array>" + shape +
         "</array></dict><key>scalar_range</key><array><integer>-5</integer><integer>40</integer>"
         "</array><key>spacing</key><array><real>0.5</real><real>0.75</real><real>2.0</real>"
         "</array></dict></plist>\n";
}

uint64_t checksum(const std::vector<float>& v) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a over the float bits
  for (float f : v) {
    uint32_t b;
    std::memcpy(&b, &f, 4);
    h = (h ^ b) * 1099511628211ull;
  }
  return h;
}

std::vector<float> read_all(const VolumeSource& s, const Box3i& box) {
  std::vector<float> v(size_t(box.count()));
  s.read_normalised(box, v.data());
  return v;
}

}  // namespace

TEST_CASE("raw round trip, both byte orders, every type", "[datasets][io]") {
  TempDir dir;
  for (ScalarType t : kTypes)
    for (bool big : {false, true}) {
      auto vol = make_volume(t);
      const std::string path = dir.file("v.raw");
      write_raw(path, *vol, big, 16);
      RawLayout layout{vol->info().dims, t, big, 16, vol->info().spacing};
      require_same(read_raw(path, layout, {}), *vol);
      if (scalar_size(t) > 1) {  // the other byte order must give different voxels
        layout.big_endian = !big;
        const VolumeData wrong = read_raw(path, layout, {});
        REQUIRE(std::memcmp(wrong.bytes.data(), vol->bytes(), vol->byte_size()) != 0);
      }
    }
}

TEST_CASE("NRRD round trip: attached and detached, raw and gzip", "[datasets][io]") {
  TempDir dir;
  for (ScalarType t : kTypes)
    for (bool detached : {false, true})
      for (bool gzip : {false, true})
        for (bool big : {false, true}) {
          auto vol = make_volume(t);
          const std::string path = dir.file(detached ? "v.nhdr" : "v.nrrd");
          write_nrrd(path, *vol, NrrdWriteOptions{detached, gzip, big});
          INFO("type " << to_string(t) << " detached " << detached << " gzip " << gzip);
          require_same(read_nrrd(path, {}), *vol);
        }
}

TEST_CASE("NRRD: space directions, type aliases, gz encoding name", "[datasets][io]") {
  TempDir dir;
  auto vol = make_volume(ScalarType::UInt16);
  const std::string data_path = dir.file("d.raw");
  write_raw(data_path, *vol, true);
  write_text(dir.file("h.nhdr"),
             "NRRD0005\n# comment\ntype: unsigned short\ndimension: 3\nspace: left-posterior-superior\n"
             "sizes: 7 5 3\nspace directions: (0.5,0,0) (0,-1.25,0) (0,0,2)\nendian: big\n"
             "encoding: raw\nmy key:=some value\ndata file: d.raw\n");
  require_same(read_nrrd(dir.file("h.nhdr"), {}), *vol);
}

TEST_CASE("NIfTI round trip: .nii and .nii.gz, both byte orders", "[datasets][io]") {
  TempDir dir;
  for (ScalarType t : kTypes)
    for (const char* name : {"v.nii", "v.nii.gz"})
      for (bool big : {false, true}) {
        auto vol = make_volume(t);
        const std::string path = dir.file(name);
        write_nifti(path, *vol, NiftiWriteOptions{big, 0.0f, 0.0f});
        INFO(name << " " << to_string(t) << " big " << big);
        require_same(read_nifti(path, {}), *vol);
      }
  // .nii.gz really is compressed, .nii is not.
  auto vol = make_volume(ScalarType::UInt8);
  write_nifti(dir.file("a.nii.gz"), *vol);
  write_nifti(dir.file("a.nii"), *vol);
  REQUIRE(read_bytes(dir.file("a.nii.gz")).substr(0, 2) == "\x1f\x8b");
  REQUIRE(fs::file_size(dir.file("a.nii")) == 352 + vol->byte_size());
}

TEST_CASE("NIfTI scl_slope/scl_inter give float32 data", "[datasets][io]") {
  TempDir dir;
  auto vol = make_volume(ScalarType::Int16);
  write_nifti(dir.file("s.nii"), *vol, NiftiWriteOptions{false, 2.0f, -3.0f});
  const VolumeData d = read_nifti(dir.file("s.nii"), {});
  REQUIRE(d.info.type == ScalarType::Float32);
  const float* f = reinterpret_cast<const float*>(d.bytes.data());
  const int16_t* s = reinterpret_cast<const int16_t*>(vol->bytes());
  for (int64_t i = 0; i < vol->info().voxel_count(); ++i) REQUIRE(f[i] == 2.0f * float(s[i]) - 3.0f);
  // (1, 0) means no scaling: the type is kept.
  write_nifti(dir.file("u.nii"), *vol, NiftiWriteOptions{false, 1.0f, 0.0f});
  REQUIRE(read_nifti(dir.file("u.nii"), {}).info.type == ScalarType::Int16);
}

TEST_CASE("stag-beetle .dat round trip", "[datasets][io]") {
  TempDir dir;
  auto vol = make_volume(ScalarType::UInt16);
  write_dat(dir.file("b.dat"), *vol);
  VolumeData d = read_dat(dir.file("b.dat"), {});
  d.info.spacing = vol->info().spacing;  // .dat stores no spacing
  require_same(d, *vol);
  REQUIRE_THROWS_AS(write_dat(dir.file("c.dat"), *make_volume(ScalarType::UInt8)), UserError);
}

TEST_CASE("open_dataset reads every format by extension, with options", "[datasets]") {
  TempDir dir;
  auto vol = make_volume(ScalarType::Int16);
  write_raw(dir.file("v.raw"), *vol, true, 0);
  write_nrrd(dir.file("v.nrrd"), *vol, NrrdWriteOptions{false, true, false});
  write_nifti(dir.file("v.nii.gz"), *vol);
  auto u16 = make_volume(ScalarType::UInt16);
  write_dat(dir.file("v.dat"), *u16);
  auto check = [&](const std::string& file, const std::vector<std::string>& opts, const Volume& want) {
    INFO(file);
    auto src = open_dataset(dataset_from_options(dir.file(file), opts));
    const Volume* v = dynamic_cast<const Volume*>(src.get());
    REQUIRE(v);
    REQUIRE(v->info().dims == want.info().dims);
    REQUIRE(std::memcmp(v->bytes(), want.bytes(), want.byte_size()) == 0);
    REQUIRE(v->info().window.lo == v->info().value_min);  // default window: the data range
    REQUIRE(v->info().window.hi == v->info().value_max);
  };
  check("v.raw", {"dims=7 5 3", "type=int16", "endian=big", "spacing=0.5 1.25 2"}, *vol);
  check("v.nrrd", {}, *vol);
  check("v.nii.gz", {}, *vol);
  check("v.dat", {}, *u16);

  // window, spacing override, resample
  auto src = open_dataset(dataset_from_options(
      dir.file("v.nrrd"), {"window=-100 100", "spacing=1 1 1", "resample=13x9x5"}));
  REQUIRE(src->info().window.lo == -100.0);
  REQUIRE(src->info().window.hi == 100.0);
  REQUIRE(src->info().dims == Index3{13, 9, 5});
  REQUIRE(src->info().spacing[0] == Approx(6.0 / 12.0));
  REQUIRE(src->info().spacing[2] == Approx(2.0 / 4.0));
  // Resampling keeps the corner voxels exactly.
  const Volume& r = dynamic_cast<const Volume&>(*src);
  REQUIRE(r.value_at({0, 0, 0}) == vol->value_at({0, 0, 0}));
  REQUIRE(r.value_at({12, 8, 4}) == vol->value_at({6, 4, 2}));
  REQUIRE(r.value_at({2, 2, 2}) == Approx((vol->value_at({1, 1, 1}))).margin(0.5));
}

TEST_CASE("XML and command-line options accept the same keys", "[datasets]") {
  XmlDocument doc = XmlDocument::parse(
      "<scene>\n  <dataset generator=\"supernova\" size=\"32 24 16\" seed=\"7\" octaves=\"3\"\n"
      "           window=\"0.1 1.5\" spacing=\"2\"/>\n"
      "  <dataset file=\"data/x.raw\" dims=\"4 4 4\" type=\"uint8\" endian=\"little\" header=\"0\"/>\n"
      "  <dataset name=\"head-ct\" bogus=\"1\"/>\n</scene>\n",
      "/some/dir/scene.xml");
  const std::vector<XmlElement> sets = doc.root("scene").children("dataset");
  const DatasetSpec a = dataset_from_xml(sets[0]);
  const DatasetSpec b = dataset_from_options(
      "supernova", {"size=32 24 16", "seed=7", "octaves=3", "window=0.1 1.5", "spacing=2"});
  for (const DatasetSpec* s : {&a, &b}) {
    REQUIRE(s->kind == DatasetSpec::Kind::Generator);
    REQUIRE(s->size == Index3{32, 24, 16});
    REQUIRE(s->seed == 7);
    REQUIRE(s->octaves == 3);
    REQUIRE(s->window->lo == 0.1);
    REQUIRE(s->spacing == std::array<double, 3>{2, 2, 2});
  }
  const DatasetSpec f = dataset_from_xml(sets[1]);
  REQUIRE(f.file == "/some/dir/data/x.raw");  // relative to the XML file
  REQUIRE(resolved_format(f) == "raw");
  // An unknown attribute is reported by the document, naming it and its line.
  dataset_from_xml(sets[2]);
  const std::string e = error_of([&] { doc.finish(); });
  REQUIRE_THAT(e, Catch::Contains("bogus") && Catch::Contains("scene.xml:5"));
  // Errors from XML values name file, line and attribute.
  XmlDocument bad = XmlDocument::parse("<dataset generator=\"supernova\"\n size=\"abc\"/>", "b.xml");
  REQUIRE_THAT(error_of([&] { dataset_from_xml(bad.root("dataset")); }),
               Catch::Contains("b.xml:1") && Catch::Contains("dataset@size"));
}

TEST_CASE("option errors: unknown key, twice, misplaced keys, missing layout", "[datasets][errors]") {
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"sise=32"}); }),
               Catch::Contains("unknown dataset key 'sise'"));
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"seed=1", "seed=2"}); }),
               Catch::Contains("given twice"));
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"size"}); }),
               Catch::Contains("key=value"));
  REQUIRE_THAT(error_of([] { dataset_from_options("x.nii", {"dims=4 4 4"}); }),
               Catch::Contains("dims"));
  REQUIRE_THAT(error_of([] { dataset_from_options("beetle", {"octaves=2"}); }),
               Catch::Contains("octaves"));
  REQUIRE_THAT(error_of([] { dataset_from_options("x.raw", {"dims=4 4 4"}); }),
               Catch::Contains("type"));
  REQUIRE_THAT(error_of([] { dataset_from_options("x.vol", {}); }),
               Catch::Contains("cannot tell the format"));
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"window=2 1"}); }),
               Catch::Contains("lo < hi"));
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"name=head-ct"}); }),
               Catch::Contains("already given"));
}

TEST_CASE("bad files: size, truncated gzip, NRRD encoding, NIfTI magic", "[datasets][errors]") {
  TempDir dir;
  auto vol = make_volume(ScalarType::UInt16);  // 7x5x3 x 2 B = 210 bytes
  write_raw(dir.file("v.raw"), *vol);
  SECTION("raw size mismatch names both sizes") {
    const std::string e = error_of([&] {
      open_dataset(dataset_from_options(dir.file("v.raw"), {"dims=7 5 4", "type=uint16"}));
    });
    REQUIRE_THAT(e, Catch::Contains("210 bytes") && Catch::Contains("280 bytes"));
  }
  SECTION(".dat size mismatch") {
    write_dat(dir.file("v.dat"), *vol);
    fs::resize_file(dir.file("v.dat"), 100);
    REQUIRE_THAT(error_of([&] { read_dat(dir.file("v.dat"), {}); }),
                 Catch::Contains("100 bytes") && Catch::Contains("216 bytes"));
  }
  SECTION("truncated gzip (NRRD attached and detached, NIfTI)") {
    auto big = make_volume(ScalarType::Float32, {40, 40, 40});
    write_nrrd(dir.file("g.nrrd"), *big, NrrdWriteOptions{false, true, false});
    fs::resize_file(dir.file("g.nrrd"), fs::file_size(dir.file("g.nrrd")) / 2);
    REQUIRE_THAT(error_of([&] { read_nrrd(dir.file("g.nrrd"), {}); }), Catch::Contains("truncated"));
    write_nrrd(dir.file("d.nhdr"), *big, NrrdWriteOptions{true, true, false});
    fs::resize_file(dir.file("d.raw.gz"), fs::file_size(dir.file("d.raw.gz")) - 20);
    REQUIRE_THAT(error_of([&] { read_nrrd(dir.file("d.nhdr"), {}); }), Catch::Contains("truncated"));
    write_nifti(dir.file("n.nii.gz"), *big);
    fs::resize_file(dir.file("n.nii.gz"), fs::file_size(dir.file("n.nii.gz")) / 3);
    REQUIRE_THAT(error_of([&] { read_nifti(dir.file("n.nii.gz"), {}); }), Catch::Contains("truncated"));
  }
  SECTION("NRRD: unknown and unsupported encodings, bad magic, missing endian") {
    const std::string body = "type: uint16\ndimension: 3\nsizes: 7 5 3\nendian: little\n";
    write_text(dir.file("e.nrrd"), "NRRD0004\n" + body + "encoding: zip\n\n");
    const std::string e = error_of([&] { read_nrrd(dir.file("e.nrrd"), {}); });
    REQUIRE_THAT(e, Catch::Contains("unknown NRRD encoding 'zip'") && Catch::Contains("e.nrrd:6"));
    write_text(dir.file("a.nrrd"), "NRRD0004\n" + body + "encoding: ascii\n\n1 2 3");
    REQUIRE_THAT(error_of([&] { read_nrrd(dir.file("a.nrrd"), {}); }),
                 Catch::Contains("'ascii' is not supported"));
    write_text(dir.file("m.nrrd"), "NRRX0004\n" + body);
    REQUIRE_THAT(error_of([&] { read_nrrd(dir.file("m.nrrd"), {}); }), Catch::Contains("not a NRRD"));
    write_text(dir.file("n.nrrd"), "NRRD0004\ntype: short\ndimension: 3\nsizes: 7 5 3\nencoding: raw\n\n");
    REQUIRE_THAT(error_of([&] { read_nrrd(dir.file("n.nrrd"), {}); }), Catch::Contains("endian"));
  }
  SECTION("NIfTI: bad magic, bad sizeof_hdr, unsupported datatype") {
    write_nifti(dir.file("m.nii"), *vol);
    std::string bytes = read_bytes(dir.file("m.nii"));
    std::string bad = bytes;
    bad.replace(344, 4, std::string("abc\0", 4));
    write_text(dir.file("bad.nii"), bad);
    REQUIRE_THAT(error_of([&] { read_nifti(dir.file("bad.nii"), {}); }), Catch::Contains("bad magic"));
    bad = bytes;
    bad[0] = 'x';
    write_text(dir.file("bad2.nii"), bad);
    REQUIRE_THAT(error_of([&] { read_nifti(dir.file("bad2.nii"), {}); }), Catch::Contains("sizeof_hdr"));
    bad = bytes;
    bad[70] = char(64);  // datatype 64: float64
    bad[71] = 0;
    write_text(dir.file("bad3.nii"), bad);
    REQUIRE_THAT(error_of([&] { read_nifti(dir.file("bad3.nii"), {}); }), Catch::Contains("datatype 64"));
    fs::resize_file(dir.file("m.nii"), 352 + 100);
    REQUIRE_THAT(error_of([&] { read_nifti(dir.file("m.nii"), {}); }),
                 Catch::Contains("452 bytes") && Catch::Contains("562 bytes"));
  }
}

TEST_CASE("dims 0 and absurd dims are refused before allocating", "[datasets][errors]") {
  TempDir dir;
  write_text(dir.file("x.raw"), "0123456789");
  REQUIRE_THAT(error_of([&] { dataset_from_options(dir.file("x.raw"), {"dims=0 4 4", "type=uint8"}); }),
               Catch::Contains("dims") && Catch::Contains(">= 1"));
  // A .dat whose header says 0.
  write_text(dir.file("z.dat"), std::string("\x00\x00\x04\x00\x04\x00", 6));
  REQUIRE_THAT(error_of([&] { read_dat(dir.file("z.dat"), {}); }), Catch::Contains(">= 1"));
  // 100000^3 float32 = 3.6 PiB: the message gives the memory needed and the machine's.
  const std::string e = error_of([&] {
    open_dataset(dataset_from_options(dir.file("x.raw"), {"dims=100000 100000 100000", "type=float32"}));
  });
  REQUIRE_THAT(e, Catch::Contains("needs 3.6 PiB") && Catch::Contains("more than this machine's"));
  // 4096^3 float32 = 256 GiB.
  REQUIRE_THAT(error_of([&] {
                 open_dataset(dataset_from_options(dir.file("x.raw"), {"dims=4096", "type=float32"}));
               }),
               Catch::Contains("three integers"));
  REQUIRE_THAT(error_of([&] {
                 open_dataset(dataset_from_options(dir.file("x.raw"), {"dims=4096x4096x4096", "type=float32"}));
               }),
               Catch::Contains("needs 256.0 GiB"));
  // Generators allocate nothing, but refuse sizes no render could hold.
  REQUIRE_THAT(error_of([] { open_dataset(dataset_from_options("supernova", {"size=5000"})); }),
               Catch::Contains("needs") && Catch::Contains("GiB"));
}

TEST_CASE("NaN in float data is rejected naming the voxel, allow_nonfinite replaces it", "[datasets][errors]") {
  TempDir dir;
  std::vector<float> v(4 * 3 * 2);
  for (size_t i = 0; i < v.size(); ++i) v[i] = float(i);
  v[(1 * 3 + 2) * 4 + 3] = std::numeric_limits<float>::quiet_NaN();  // voxel (3, 2, 1)
  v[0] = std::numeric_limits<float>::infinity();
  auto vol = Volume::from_floats({4, 3, 2}, {1, 1, 1}, std::vector<float>(v));
  write_raw(dir.file("f.raw"), *vol);
  write_nifti(dir.file("f.nii"), *vol);
  for (const char* f : {"f.raw", "f.nii"}) {
    std::vector<std::string> opts;
    if (std::string(f) == "f.raw") opts = {"dims=4 3 2", "type=float32"};
    INFO(f);
    // The first non-finite voxel in memory order is (0, 0, 0) (+Inf), then (3, 2, 1).
    const std::string e = error_of([&] { open_dataset(dataset_from_options(dir.file(f), opts)); });
    REQUIRE_THAT(e, Catch::Contains("voxel (0, 0, 0)") && Catch::Contains("+Inf") &&
                        Catch::Contains("2 voxel(s)"));
    opts.push_back("allow_nonfinite=on");
    auto src = open_dataset(dataset_from_options(dir.file(f), opts));
    const Volume& ok = dynamic_cast<const Volume&>(*src);
    REQUIRE(ok.value_at({3, 2, 1}) == 1.0);   // NaN -> smallest finite value
    REQUIRE(ok.value_at({0, 0, 0}) == 22.0);  // +Inf -> largest finite value
  }
  std::vector<float> w(8, 1.0f);
  w[5] = std::numeric_limits<float>::quiet_NaN();  // voxel (1, 0, 1)
  write_raw(dir.file("g.raw"), *Volume::from_floats({2, 2, 2}, {1, 1, 1}, w));
  REQUIRE_THAT(error_of([&] {
                 open_dataset(dataset_from_options(dir.file("g.raw"), {"dims=2 2 2", "type=float32"}));
               }),
               Catch::Contains("voxel (1, 0, 1)") && Catch::Contains("NaN"));
}

TEST_CASE("InVesalius projects: shape order, spacing, range, errors", "[datasets][io]") {
  TempDir dir;
  // shape [nz, ny, nx] = [2, 3, 4]; voxel (x, y, z) holds x + 10 y + 20 z - 5 (x fastest).
  std::string matrix;
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x) {
        const int16_t v = int16_t(x + 10 * y + 20 * z - 5);
        matrix.append(reinterpret_cast<const char*>(&v), 2);
      }
  const std::string shape = "<integer>2</integer><integer>3</integer><integer>4</integer>";
  // The matrix first: the reader needs a second pass.
  write_tar_gz(dir.file("p.inv3"), {{"matrix.dat", matrix}, {"main.plist", inv3_plist(shape, "int16")}});
  auto src = open_dataset(dataset_from_options(dir.file("p.inv3"), {}));
  const Volume& v = dynamic_cast<const Volume&>(*src);
  REQUIRE(v.info().dims == Index3{4, 3, 2});
  REQUIRE(v.info().spacing == std::array<double, 3>{0.5, 0.75, 2.0});
  REQUIRE(v.value_at({3, 0, 0}) == -2.0);
  REQUIRE(v.value_at({0, 2, 0}) == 15.0);
  REQUIRE(v.value_at({3, 2, 1}) == 38.0);
  REQUIRE(v.info().window.lo == -5.0);  // the plist's scalar_range
  REQUIRE(v.info().window.hi == 40.0);

  write_tar_gz(dir.file("s.inv3"), {{"main.plist", inv3_plist(shape, "int16")}, {"matrix.dat", matrix.substr(10)}});
  REQUIRE_THAT(error_of([&] { read_inv3(dir.file("s.inv3"), {}); }),
               Catch::Contains("38 bytes") && Catch::Contains("48 bytes"));
  write_tar_gz(dir.file("t.inv3"), {{"main.plist", inv3_plist(shape, "float64")}, {"matrix.dat", matrix}});
  REQUIRE_THAT(error_of([&] { read_inv3(dir.file("t.inv3"), {}); }), Catch::Contains("float64"));
  write_tar_gz(dir.file("n.inv3"), {{"matrix.dat", matrix}});
  REQUIRE_THAT(error_of([&] { read_inv3(dir.file("n.inv3"), {}); }), Catch::Contains("no main.plist"));
  write_text(dir.file("junk.inv3"), "this is not a tar file at all");
  REQUIRE_THAT(error_of([&] { read_inv3(dir.file("junk.inv3"), {}); }), Catch::Contains("junk.inv3"));
}

TEST_CASE("the Debian cranium: head-ct and head-ct-256", "[datasets][head-ct]") {
  REQUIRE(fs::exists(kHeadCtPath));  // bash bootstrap.sh installs invesalius-examples
  auto src = open_dataset(dataset_from_options("head-ct", {}));
  const VolumeInfo& info = src->info();
  REQUIRE(info.dims == Index3{256, 256, 108});
  REQUIRE(info.type == ScalarType::Int16);
  REQUIRE(info.spacing[0] == Approx(0.957).margin(1e-3));
  REQUIRE(info.spacing[1] == Approx(0.957).margin(1e-3));
  REQUIRE(info.spacing[2] == Approx(1.5).margin(1e-3));
  // HU range: the file declares -1024..3033 (the default window); the voxels reach 2986.
  REQUIRE(info.value_min == -1024.0);
  REQUIRE(info.value_max <= 3033.0);
  REQUIRE(info.value_max > 2900.0);
  REQUIRE(info.window.lo == -1024.0);
  REQUIRE(info.window.hi == 3033.0);
  // Orientation: superior is +z (the top slice is above the vertex, the bottom one cuts the
  // skull base) and the face is +y (in the lower slices tissue reaches far further towards +y:
  // the nose and jaw; towards -y only the back of the head and the table are found).
  const Volume& v = dynamic_cast<const Volume&>(*src);
  auto tissue = [&](int64_t y0, int64_t y1, int64_t z0, int64_t z1) {
    int64_t n = 0;
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = y0; y < y1; ++y)
        for (int64_t x = 0; x < 256; x += 2) n += v.value_at({x, y, z}) > -300.0;
    return n;
  };
  REQUIRE(tissue(0, 256, 104, 108) * 10 < tissue(0, 256, 0, 4));
  // In the mid-sagittal plane x = 128: the most anterior and most posterior tissue rows of the
  // lower slices (face) and of the upper slices (brain case).
  auto extent_y = [&](int64_t z0, int64_t z1) {
    std::array<int64_t, 2> r{256, -1};
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < 256; ++y)
        if (v.value_at({128, y, z}) > -300.0) r = {std::min(r[0], y), std::max(r[1], y)};
    return r;
  };
  const auto low = extent_y(0, 36), high = extent_y(60, 100);
  REQUIRE(low[1] - high[1] > 20);  // the nose sticks out towards +y
  REQUIRE(high[0] - low[0] < 10);  // the back of the head does not move


  auto r = open_dataset(dataset_from_options("head-ct-256", {}));
  REQUIRE(r->info().dims == Index3{256, 256, 256});
  REQUIRE(r->info().spacing[0] == Approx(info.spacing[0]).epsilon(1e-9));
  REQUIRE(r->info().spacing[2] == Approx(107.0 * 1.5 / 255.0).epsilon(1e-9));
  for (int a = 0; a < 3; ++a) REQUIRE(r->info().extent_mm()[a] == Approx(info.extent_mm()[a]));
  REQUIRE(r->info().window.hi == 3033.0);
  const Volume& rv = dynamic_cast<const Volume&>(*r);
  REQUIRE(rv.value_at({255, 255, 255}) == v.value_at({255, 255, 107}));
  REQUIRE(rv.value_at({10, 20, 0}) == v.value_at({10, 20, 0}));
}

TEST_CASE("generators: deterministic, thread-independent, regions match", "[datasets][generators]") {
  for (const char* name : {"supernova", "beetle"}) {
    INFO(name);
    auto a = open_dataset(dataset_from_options(name, {"size=40 36 32", "seed=5"}));
    auto b = open_dataset(dataset_from_options(name, {"size=40 36 32", "seed=5"}));
    const Box3i all = a->info().voxel_box();
    const std::vector<float> va = read_all(*a, all);
    REQUIRE(checksum(va) == checksum(read_all(*b, all)));
    auto c = open_dataset(dataset_from_options(name, {"size=40 36 32", "seed=6"}));
    REQUIRE(checksum(va) != checksum(read_all(*c, all)));

    // Two threads reading halves concurrently give the same voxels as one thread.
    std::vector<float> two(va.size());
    const int64_t slab = 40 * 36;
    std::thread t1([&] { a->read_normalised({{0, 0, 0}, {40, 36, 16}}, two.data()); });
    std::thread t2([&] { a->read_normalised({{0, 0, 16}, {40, 36, 32}}, two.data() + 16 * slab); });
    t1.join();
    t2.join();
    REQUIRE(checksum(two) == checksum(va));

    // A brick read alone equals the same region of the whole read.
    const Box3i brick{{7, 9, 11}, {23, 30, 20}};
    const std::vector<float> vb = read_all(*a, brick);
    size_t i = 0;
    bool same = true;
    for (int64_t z = brick.lo[2]; z < brick.hi[2]; ++z)
      for (int64_t y = brick.lo[1]; y < brick.hi[1]; ++y)
        for (int64_t x = brick.lo[0]; x < brick.hi[0]; ++x)
          same = same && vb[i++] == va[size_t((z * 36 + y) * 40 + x)];
    REQUIRE(same);
    for (float f : va) REQUIRE((f >= 0.0f && f <= 1.0f));
  }
}

// The simulator builds bricks with every hardware thread: the bricks must not depend on it.
TEST_CASE("bricks built with 1 and 3 threads are identical", "[datasets][generators]") {
  auto source = open_dataset(dataset_from_options("supernova", {"size=40 36 32", "seed=5"}));
  const BrickLayout layout(source->info().dims, 8, 1);
  // Cull the low-entropy bricks, so that culled and kept bricks are both compared.
  const TransparencyTest transparent = [](float, float hi) { return hi < 0.2f; };
  const BrickedVolume one(*source, layout, transparent, 1);
  const BrickedVolume three(*source, layout, transparent, 3);
  REQUIRE(one.stats().culled > 0);
  REQUIRE(one.stats().kept > 0);
  for (int64_t id = 0; id < layout.brick_count(); ++id) {
    const Brick& a = one.brick(id);
    const Brick& b = three.brick(id);
    INFO("brick " << id);
    REQUIRE(a.culled == b.culled);
    REQUIRE(a.value_min == b.value_min);
    REQUIRE(a.value_max == b.value_max);
    REQUIRE(a.empty_distance == b.empty_distance);
    if (!a.culled)
      REQUIRE(std::memcmp(a.data.get(), b.data.get(),
                          size_t(a.storage_voxels()) * 4 * sizeof(float)) == 0);
  }
}

TEST_CASE("generators: shapes and documented ranges", "[datasets][generators]") {
  SupernovaSource nova({48, 48, 48}, 1);
  REQUIRE(nova.info().window.lo == 0.0);
  REQUIRE(nova.info().window.hi == 1.6);
  REQUIRE(nova.info().type == ScalarType::Float32);
  std::vector<float> v(size_t(48 * 48 * 48));
  nova.read_values(nova.info().voxel_box(), v.data());
  int64_t shell = 0;
  for (float f : v) {
    REQUIRE((f >= 0.0f && f <= 1.6f));
    shell += f > 0.6f;
  }
  // A shell: a modest fraction of the box is high; the centre and the corners are low.
  REQUIRE(shell > int64_t(v.size()) / 50);
  REQUIRE(shell < int64_t(v.size()) / 3);
  REQUIRE(nova.value_at({24, 24, 24}) < 0.4f);
  REQUIRE(nova.value_at({0, 0, 0}) < 0.2f);

  BeetleSource beetle({64, 64, 64}, 1);
  REQUIRE(beetle.info().type == ScalarType::UInt16);
  REQUIRE(beetle.info().window.hi == 4095.0);
  std::vector<float> w(size_t(64 * 64 * 64));
  beetle.read_values(beetle.info().voxel_box(), w.data());
  int64_t empty = 0, cuticle = 0;
  for (float f : w) {
    REQUIRE(f == std::round(f));
    REQUIRE((f >= 0.0f && f <= 4095.0f));
    empty += f < 50.0f;
    cuticle += f > 1500.0f;
  }
  REQUIRE(empty > int64_t(w.size()) * 3 / 4);  // mostly empty space
  REQUIRE(cuticle > 500);
  // resample= on a generator evaluates the field on the new grid over the same extent.
  auto r = open_dataset(dataset_from_options("beetle", {"size=64", "resample=32"}));
  REQUIRE(r->info().dims == Index3{32, 32, 32});
  REQUIRE(r->info().spacing[0] == Approx(63.0 / 31.0));
}

// The fraction of brick_size^3 bricks of `s` holding a value above `threshold` (data units).
double occupied_bricks(const VolumeSource& s, int brick_size, float threshold) {
  const Index3 d = s.info().dims;
  const std::vector<float> v = read_all(s, s.info().voxel_box());
  const float t = float(threshold / s.info().window.hi);  // read_all gives window-normalised
  const Index3 n{d[0] / brick_size, d[1] / brick_size, d[2] / brick_size};
  std::vector<char> hit(size_t(n[0] * n[1] * n[2]), 0);
  for (int64_t z = 0; z < n[2] * brick_size; ++z)
    for (int64_t y = 0; y < n[1] * brick_size; ++y)
      for (int64_t x = 0; x < n[0] * brick_size; ++x)
        if (v[size_t((z * d[1] + y) * d[0] + x)] > t)
          hit[size_t(((z / brick_size) * n[1] + y / brick_size) * n[0] + x / brick_size)] = 1;
  return double(std::count(hit.begin(), hit.end(), 1)) / double(hit.size());
}

TEST_CASE("beetle fill: the default is the body plan unchanged, occupancy grows with fill",
          "[datasets][generators]") {
  // Without fill the options give the body plan itself. (That the body plan did not change
  // when fill= came was checked once, by the volume's hash before and after; a hash written
  // here would hold for one compiler only: clang and gcc round the noise differently.)
  BeetleSource plain({64, 64, 64}, 1);
  auto from_options = open_dataset(dataset_from_options("beetle", {"size=64", "seed=1"}));
  REQUIRE(checksum(read_all(plain, plain.info().voxel_box())) ==
          checksum(read_all(*from_options, from_options->info().voxel_box())));
  const double natural = BeetleSource::natural_fill(1);
  REQUIRE(natural == Approx(0.45).margin(0.02));  // as documented
  // Its own height as fill gives the same insect (a stretch by 1, up to float rounding).
  const BeetleSource same({64, 64, 64}, 1, {1, 1, 1}, natural);
  REQUIRE(occupied_bricks(same, 8, 300) == occupied_bricks(plain, 8, 300));
  double last = 0;
  for (const char* fill : {"0.2", "0.35", "0.6", "0.78"}) {
    INFO("fill " << fill);
    auto b = open_dataset(dataset_from_options("beetle", {"size=64", std::string("fill=") + fill}));
    const double tissue = occupied_bricks(*b, 8, 300), cuticle = occupied_bricks(*b, 8, 1900);
    REQUIRE(tissue > last);
    REQUIRE(cuticle > 0);
    REQUIRE(cuticle <= tissue);
    last = tissue;
  }
  // Out of range or for another generator: the user's value, named.
  REQUIRE_THAT(error_of([] { open_dataset(dataset_from_options("beetle", {"fill=0.95"})); }),
               Catch::Contains("fill 0.95 stretches the insect out of the box"));
  REQUIRE_THAT(error_of([] { dataset_from_options("beetle", {"fill=0"}); }),
               Catch::Contains("(0, 1]"));
  REQUIRE_THAT(error_of([] { dataset_from_options("supernova", {"fill=0.5"}); }),
               Catch::Contains("applies only to beetle"));
}

TEST_CASE("brick memory estimate and describe_dataset", "[datasets]") {
  const BrickMemoryEstimate e = estimate_brick_memory({257, 257, 257}, 32);
  REQUIRE(e.counts == Index3{8, 8, 8});
  REQUIRE(e.bricks == 512);
  // Per axis: 34 + 6 * 35 + 34 stored voxels (ghost 1, clamped at the borders).
  REQUIRE(e.stored_voxels == int64_t(278) * 278 * 278);
  REQUIRE(e.bytes == double(e.stored_voxels) * Brick::kBytesPerStoredVoxel);
  REQUIRE(Brick::kBytesPerStoredVoxel == 17);  // float scalar + xyz gradient + distance byte
  REQUIRE(estimate_brick_memory({1, 1, 1}, 32).stored_voxels == 8);  // 2 per axis at least
  auto src = open_dataset(dataset_from_options("supernova", {"size=64"}));
  const std::string d = describe_dataset(*src, 32);
  REQUIRE_THAT(d, Catch::Contains("64 x 64 x 64") && Catch::Contains("2 x 2 x 2 = 8") &&
                      Catch::Contains("float32") && Catch::Contains("0 .. 1.6"));
}
