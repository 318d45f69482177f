// The dashboard's files: maps a request path to a regular file under the web
// root, or to nothing. Nothing outside the root is ever reachable: `..` and
// `.` segments, dot-files, backslashes, NUL and control bytes are refused,
// symlinks are resolved and the result must still lie under the root
// (compared component by component, so /srv/web-evil is not under /srv/web).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace efeplan::server {

class StaticFiles {
 public:
  // A root that does not exist serves nothing (every lookup is nullopt).
  explicit StaticFiles(const std::filesystem::path& root);

  [[nodiscard]] const std::filesystem::path& root() const { return root_; }
  [[nodiscard]] bool available() const { return !root_.empty(); }

  // `url_path` is the percent-decoded path of the request ("/", "/app.js").
  // A directory maps to its index.html.
  [[nodiscard]] std::optional<std::filesystem::path> resolve(std::string_view url_path) const;

  // Content-Type for a file name by its extension.
  static std::string_view content_type(const std::filesystem::path& file);

 private:
  std::filesystem::path root_;  // canonical, or empty
};

}  // namespace efeplan::server
