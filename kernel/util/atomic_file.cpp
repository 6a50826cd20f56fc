#include "kernel/util/atomic_file.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <system_error>
#include <utility>

#include "kernel/util/error.h"

namespace sortlast {

namespace fs = std::filesystem;

std::string temporary_sibling(const std::string& path) {
  return path + ".tmp-" + std::to_string(::getpid());
}

AtomicFileSet::AtomicFileSet(std::string what) : what_(std::move(what)) {}

AtomicFileSet::~AtomicFileSet() {
  for (const Staged& s : staged_) {
    std::error_code ec;
    fs::remove(s.tmp, ec);  // best effort: the failure that got us here is the one to report
  }
}

void AtomicFileSet::stage(const std::string& path,
                          const std::function<void(const std::string& tmp)>& write_to) {
  const fs::path parent = fs::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty() && !fs::is_directory(parent, ec)) {
    ec.clear();
    fs::create_directories(parent, ec);
    if (ec)
      throw UserError(SourceLocation{path, 0, ""}, "cannot write " + what_ +
                                                       ": cannot create directory " +
                                                       parent.string() + ": " + ec.message());
  }
  // Listed before it is written, so that a half-written temporary file is removed too.
  staged_.push_back(Staged{path, temporary_sibling(path)});
  write_to(staged_.back().tmp);
}

void AtomicFileSet::stage_text(const std::string& path, std::string_view text) {
  stage(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (out) out.write(text.data(), std::streamsize(text.size()));
    if (out) out.close();
    if (!out)
      throw UserError(SourceLocation{path, 0, ""},
                      "cannot write " + what_ + ": cannot write " + tmp);
  });
}

void AtomicFileSet::commit() {
  while (!staged_.empty()) {
    const Staged& s = staged_.front();
    std::error_code ec;
    fs::rename(s.tmp, s.target, ec);
    if (ec)
      throw UserError(
          SourceLocation{s.target, 0, ""},
          "cannot write " + what_ + ": cannot rename " + s.tmp + " into place: " + ec.message());
    staged_.erase(staged_.begin());
  }
}

void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write_to,
                           const std::string& what) {
  AtomicFileSet file(what);
  file.stage(path, write_to);
  file.commit();
}

void write_text_atomically(const std::string& path, std::string_view text,
                           const std::string& what) {
  AtomicFileSet file(what);
  file.stage_text(path, text);
  file.commit();
}

}  // namespace sortlast
