// Replacing files so that a reader, or a crash, sees the old contents or the new, never a part:
// the new contents go to a temporary sibling ("<path>.tmp-<pid>", same directory, so that the
// rename(2) over the target is atomic), which is renamed over the target once complete. On any
// failure the temporary file is removed and the target is left as it was. A missing parent
// directory is created first (users name outputs like out/frame.exr).
//
// No fsync: the project's outputs are results a run can write again, and the guarantee wanted
// is "never half a file" for readers and for a killed process, not durability across a power
// cut. (The run journal, which must survive one, syncs itself: sim/runner.cpp.)
#pragma once

#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace sortlast {

// The temporary sibling of `path` that the functions below fill: "<path>.tmp-<pid>".
std::string temporary_sibling(const std::string& path);

// Several files replaced together: every file is staged (complete in its temporary sibling)
// before commit() renames any into place, so that a failure while staging leaves every target
// untouched. Each rename is atomic, the set as a whole is not: a rename failing in commit() leaves
// the files renamed before it replaced. Temporary files not renamed are removed by the
// destructor. `what` names the kind of file in messages ("cannot write <what>: ...").
class AtomicFileSet {
 public:
  explicit AtomicFileSet(std::string what = "file");
  ~AtomicFileSet();
  AtomicFileSet(const AtomicFileSet&) = delete;
  AtomicFileSet& operator=(const AtomicFileSet&) = delete;

  // Calls write_to(tmp) to fill the temporary sibling of `path`. An exception of write_to
  // propagates as it is (the temporary file is removed when the set is destroyed); a missing
  // parent directory that cannot be created is a UserError naming `path`.
  void stage(const std::string& path, const std::function<void(const std::string& tmp)>& write_to);
  // stage() with `text` as the file's bytes; a failed write is a UserError naming `path`.
  void stage_text(const std::string& path, std::string_view text);
  // Renames every staged file over its target, in staging order; a failed rename is a UserError
  // naming the target.
  void commit();

 private:
  struct Staged {
    std::string target, tmp;
  };
  std::string what_;
  std::vector<Staged> staged_;  // not yet renamed
};

// One file: AtomicFileSet with a single stage() and commit(). Throws what they throw.
void write_file_atomically(const std::string& path,
                           const std::function<void(const std::string& tmp)>& write_to,
                           const std::string& what = "file");
void write_text_atomically(const std::string& path, std::string_view text,
                           const std::string& what = "file");

}  // namespace sortlast
