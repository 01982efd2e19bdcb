#include "src/io/files.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace ghostflip::io {

void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream o(tmp);
    o << text;
    if (!o) throw std::runtime_error("cannot write " + tmp);
  }
  std::filesystem::rename(tmp, path);
}

std::string xml_escape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (const char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::vector<std::string> Manifest::clean_previous() {
  namespace fs = std::filesystem;
  std::vector<std::string> removed, folders;
  std::ifstream in(folder_ + "/" + kName);
  for (std::string line; std::getline(in, line);) {
    // Only plain relative paths inside the folder: a manifest edited to
    // name ../x or /x must not remove anything outside it.
    if (line.empty() || line[0] == '/' || line.find("..") != std::string::npos) continue;
    if (line.back() == '/') {
      folders.push_back(line);
      continue;
    }
    for (const std::string& f : {line, line + ".tmp"}) {
      std::error_code ec;
      if (fs::remove(folder_ + "/" + f, ec)) removed.push_back(f);
    }
  }
  for (auto it = folders.rbegin(); it != folders.rend(); ++it) {
    std::error_code ec;
    if (fs::is_empty(folder_ + "/" + *it, ec) && fs::remove(folder_ + "/" + *it, ec)) removed.push_back(*it);
  }
  files_.clear();
  known_.clear();
  add(std::string(kName));
  return removed;
}

void Manifest::resume() {
  files_.clear();
  known_.clear();
  std::ifstream in(folder_ + "/" + kName);
  for (std::string line; std::getline(in, line);)
    if (!line.empty() && known_.insert(line).second) files_.push_back(line);
  add(std::string(kName));
}

void Manifest::remove(const std::string& relative) {
  std::error_code ec;
  std::filesystem::remove(folder_ + "/" + relative, ec);
  std::filesystem::remove(folder_ + "/" + relative + ".tmp", ec);
  if (known_.erase(relative) == 0) return;
  files_.erase(std::find(files_.begin(), files_.end(), relative));
  save();
}

void Manifest::add(const std::string& relative) {
  if (!known_.insert(relative).second) return;
  files_.push_back(relative);
  save();
}

void Manifest::add(const std::vector<std::string>& relative) {
  bool any = false;
  for (const std::string& r : relative)
    if (known_.insert(r).second) {
      files_.push_back(r);
      any = true;
    }
  if (any) save();
}

void Manifest::save() const {
  std::string text;
  for (const std::string& f : files_) text += f + "\n";
  write_atomically(folder_ + "/" + kName, text);
}

}  // namespace ghostflip::io
