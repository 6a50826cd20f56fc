// kernel/util/atomic_file.h: a success replaces the target whole; a failure leaves the target as
// it was and no temporary file behind, and names the path; a set stages every file before it
// renames any.
#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "kernel/util/atomic_file.h"
#include "sim_test_support.h"

using namespace sortlast;
using Catch::Matchers::Contains;
using sortlast::sim::test::file_text;
using sortlast::sim::test::TempFile;
namespace fs = std::filesystem;

namespace {

// The names in `dir`, sorted.
std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(dir))
    names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

TEST_CASE("atomic file: a write replaces the target and leaves nothing else", "[atomic_file]") {
  TempFile file("target.txt", "old contents");
  const std::string path = file.path().string();
  write_text_atomically(path, "new\ncontents");
  CHECK(file_text(path) == "new\ncontents");
  CHECK(entries(file.path().parent_path()) == std::vector<std::string>{"target.txt"});

  // The function form: it fills the temporary sibling, which is not the target.
  write_file_atomically(path, [&](const std::string& tmp) {
    CHECK(tmp == temporary_sibling(path));
    CHECK(fs::path(tmp).parent_path() == file.path().parent_path());
    std::ofstream(tmp) << "from a function";
  });
  CHECK(file_text(path) == "from a function");
  CHECK(entries(file.path().parent_path()) == std::vector<std::string>{"target.txt"});
}

TEST_CASE("atomic file: a missing parent directory is created", "[atomic_file]") {
  TempFile file("placeholder", "");
  const fs::path target = file.path().parent_path() / "a" / "b" / "out.txt";
  write_text_atomically(target.string(), "x");
  CHECK(file_text(target) == "x");
}

TEST_CASE("atomic file: a failing writer leaves the target untouched and no temporary file",
          "[atomic_file]") {
  TempFile file("target.txt", "old contents");
  const std::string path = file.path().string();
  CHECK_THROWS_WITH(write_file_atomically(path,
                                          [](const std::string& tmp) {
                                            std::ofstream(tmp) << "half";
                                            throw std::runtime_error("writer failed");
                                          }),
                    "writer failed");
  CHECK(file_text(path) == "old contents");
  CHECK(entries(file.path().parent_path()) == std::vector<std::string>{"target.txt"});
}

TEST_CASE("atomic file: failures name the target", "[atomic_file][errors]") {
  TempFile file("target.txt", "old contents");
  const fs::path dir = file.path().parent_path();
  SECTION("the temporary file cannot be written") {
    // A non-empty directory where the temporary file would go.
    fs::create_directories(fs::path(temporary_sibling(file.path().string())) / "x");
    CHECK_THROWS_WITH(write_text_atomically(file.path().string(), "new", "widget"),
                      Contains(file.path().string() + ": cannot write widget: cannot write"));
    CHECK(file_text(file.path()) == "old contents");
  }
  SECTION("the rename fails") {
    // A non-empty directory as the target: rename(2) cannot replace it with a file.
    const fs::path target = dir / "occupied";
    fs::create_directories(target / "x");
    CHECK_THROWS_WITH(write_text_atomically(target.string(), "new"),
                      Contains(target.string() + ": cannot write file: cannot rename"));
    CHECK(fs::is_directory(target / "x"));
    CHECK(entries(dir) == std::vector<std::string>{"occupied", "target.txt"});
  }
  SECTION("the parent cannot be created") {
    const fs::path target = file.path() / "below-a-file.txt";
    CHECK_THROWS_AS(write_text_atomically(target.string(), "new"), UserError);
    CHECK(file_text(file.path()) == "old contents");
  }
}

TEST_CASE(
    "atomic file set: a failure while staging renames nothing and removes every temporary "
    "file",
    "[atomic_file]") {
  TempFile file("a.txt", "old a");
  const fs::path dir = file.path().parent_path();
  std::ofstream(dir / "b.txt") << "old b";
  {
    AtomicFileSet set("results file");
    set.stage_text((dir / "a.txt").string(), "new a");
    CHECK_THROWS_WITH(set.stage((dir / "b.txt").string(),
                                [](const std::string&) { throw UserError("b failed"); }),
                      "b failed");
  }
  CHECK(file_text(dir / "a.txt") == "old a");
  CHECK(file_text(dir / "b.txt") == "old b");
  CHECK(entries(dir) == std::vector<std::string>{"a.txt", "b.txt"});

  AtomicFileSet set;
  set.stage_text((dir / "a.txt").string(), "new a");
  set.stage_text((dir / "b.txt").string(), "new b");
  CHECK(file_text(dir / "a.txt") == "old a");  // nothing is renamed before commit()
  set.commit();
  CHECK(file_text(dir / "a.txt") == "new a");
  CHECK(file_text(dir / "b.txt") == "new b");
  CHECK(entries(dir) == std::vector<std::string>{"a.txt", "b.txt"});
}
