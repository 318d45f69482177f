// Static file resolution under the web root (see static_files.hpp).
#include "efeplan/server/static_files.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <utility>

namespace efeplan::server {

namespace fs = std::filesystem;

StaticFiles::StaticFiles(const fs::path& root) {
  std::error_code ec;
  fs::path canonical = fs::canonical(root, ec);
  if (!ec && fs::is_directory(canonical, ec)) root_ = std::move(canonical);
}

namespace {

// true when `p` (canonical) is `root` or lies beneath it.
bool is_under(const fs::path& root, const fs::path& p) {
  auto r = root.begin();
  auto q = p.begin();
  for (; r != root.end(); ++r, ++q) {
    if (q == p.end() || *q != *r) return false;
  }
  return true;
}

bool safe_segment(std::string_view s) {
  if (s.empty() || s.front() == '.') return false;  // ".", "..", dot-files
  return std::none_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u < 0x20 || u == 0x7f || c == '\\' || c == ':';
  });
}

}  // namespace

std::optional<fs::path> StaticFiles::resolve(std::string_view url_path) const {
  if (root_.empty() || url_path.empty() || url_path.front() != '/') return std::nullopt;
  if (url_path.size() > 1024) return std::nullopt;
  fs::path candidate = root_;
  std::size_t pos = 1;
  while (pos <= url_path.size()) {
    const std::size_t next = std::min(url_path.find('/', pos), url_path.size());
    const std::string_view seg = url_path.substr(pos, next - pos);
    if (!(seg.empty() && next == url_path.size())) {  // a trailing '/' is allowed
      if (!safe_segment(seg)) return std::nullopt;
      candidate /= fs::path(std::string(seg));
    }
    pos = next + 1;
  }
  std::error_code ec;
  if (fs::is_directory(candidate, ec)) {
    candidate /= "index.html";
  } else if (url_path.back() == '/') {
    return std::nullopt;  // "/file.js/" names a folder that is not there
  }
  fs::path real = fs::canonical(candidate, ec);
  if (ec || !is_under(root_, real)) return std::nullopt;
  if (!fs::is_regular_file(real, ec) || ec) return std::nullopt;
  return real;
}

std::string_view StaticFiles::content_type(const fs::path& file) {
  static constexpr std::array<std::pair<std::string_view, std::string_view>, 17> kTypes = {{
      {".html", "text/html; charset=utf-8"},
      {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".map", "application/json"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"},
      {".ico", "image/x-icon"},
      {".woff2", "font/woff2"},
      {".woff", "font/woff"},
      {".txt", "text/plain; charset=utf-8"},
      {".wasm", "application/wasm"},
      {".webp", "image/webp"},
  }};
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const auto& [e, type] : kTypes) {
    if (e == ext) return type;
  }
  return "application/octet-stream";
}

}  // namespace efeplan::server
