// The bad-input corpus (tests/bad-input/): every case must end with exit status 2 (bad input: not
// 0, not 3 = internal error, not a signal), a message holding each expected part (the file and
// line or the field), and nothing written into its output directory.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

namespace fs = std::filesystem;

namespace {

struct BadCase {
  std::string name, args;
  std::vector<std::string> expect;
  int line = 0;
};

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

std::vector<std::string> split(const std::string& s, const std::string& sep) {
  std::vector<std::string> out;
  size_t at = 0;
  for (size_t next; (next = s.find(sep, at)) != std::string::npos; at = next + sep.size())
    out.push_back(trim(s.substr(at, next - at)));
  out.push_back(trim(s.substr(at)));
  return out;
}

const fs::path kCorpus = fs::path(SORTLAST_SOURCE_DIR) / "tests" / "bad-input";

std::vector<BadCase> load_cases() {
  std::ifstream in(kCorpus / "cases.txt");
  REQUIRE(in);
  std::vector<BadCase> cases;
  int number = 0;
  for (std::string line; std::getline(in, line);) {
    ++number;
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    const std::vector<std::string> parts = split(line, " | ");
    INFO("cases.txt:" << number << ": " << line);
    REQUIRE(parts.size() == 3);
    cases.push_back(BadCase{parts[0], parts[1], split(parts[2], " && "), number});
  }
  return cases;
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (size_t at = 0; (at = s.find(from, at)) != std::string::npos; at += to.size())
    s.replace(at, from.size(), to);
  return s;
}

size_t files_under(const fs::path& dir) {
  size_t n = 0;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    n += e.is_regular_file() ? 1 : 0;
  return n;
}

}  // namespace

TEST_CASE("the bad-input corpus: located messages, exit status 2, no output", "[errors][corpus]") {
  const std::vector<BadCase> cases = load_cases();
  CHECK(cases.size() >= 40);
  const fs::path scratch =
      fs::temp_directory_path() / ("sortlast-bad-input-" + std::to_string(::getpid()));
  for (const BadCase& c : cases) {
    DYNAMIC_SECTION(c.name) {
      const fs::path out = scratch / c.name;
      fs::remove_all(out);
      const fs::path log = scratch / (c.name + ".log");
      fs::create_directories(scratch);
      const std::string args = replace_all(c.args, "{out}", out.string());
      const std::string cmd = "cd " + (kCorpus / "files").string() + " && " +
                              std::string(SORTLAST_BINARY_DIR) + "/sortlast " + args + " >" +
                              log.string() + " 2>&1";
      const int raw = std::system(cmd.c_str());
      std::ifstream in(log);
      std::stringstream text;
      text << in.rdbuf();
      INFO("cases.txt:" << c.line << ": sortlast " << args << "\n" << text.str());
      REQUIRE(WIFEXITED(raw));
      CHECK(WEXITSTATUS(raw) == 2);
      for (const std::string& e : c.expect) CHECK(text.str().find(e) != std::string::npos);
      CHECK(files_under(out) == 0);
    }
  }
  fs::remove_all(scratch);
}
