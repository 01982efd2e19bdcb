#pragma once
// Small file helpers of the writers.
#include <set>
#include <string>
#include <vector>

namespace ghostflip::io {

/// Writes text to path through path.tmp and a rename, so a reader never sees
/// a half-written file. Throws std::runtime_error.
void write_atomically(const std::string& path, const std::string& text);

/// s with &, <, > and " as XML entities (for attribute values and text).
std::string xml_escape(const std::string& s);

/// The files a run wrote into its output folder, one path per line relative
/// to the folder, in <folder>/ghostflip-manifest.txt (rewritten atomically
/// as files are added). A rerun into the folder removes what the previous
/// run's manifest lists, and nothing else: earlier builds removed every
/// file matching frame_*.h5 or *.xmf, the user's own included. Rank 0 only.
class Manifest {
 public:
  static constexpr const char* kName = "ghostflip-manifest.txt";
  explicit Manifest(std::string folder) : folder_(std::move(folder)) {}
  /// Removes the files (and their .tmp forms) of the previous manifest, then
  /// the folders it lists once empty; starts an empty manifest. Returns what
  /// was removed (relative paths). Throws std::runtime_error.
  std::vector<std::string> clean_previous();
  /// Goes on with the previous manifest (a restart: the files stay).
  void resume();
  /// Removes a file it lists (and its .tmp form) and drops it from the list.
  void remove(const std::string& relative);
  /// Records a file (relative path) and rewrites the manifest when it is new.
  void add(const std::string& relative);
  void add(const std::vector<std::string>& relative);

 private:
  void save() const;
  std::string folder_;
  std::vector<std::string> files_;
  std::set<std::string> known_;
};

}  // namespace ghostflip::io
