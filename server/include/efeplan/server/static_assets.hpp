// The dashboard's files as the server sends them: only what the web root's
// manifest (static-files.txt) lists, read once at start-up, compressed once
// (gzip, and Brotli where the client takes it) and kept in memory with their
// validators (ETag, Last-Modified) and cache lifetimes. Nothing is read or
// compressed per request.
//
// The manifest: one path a line, relative to the web root, '/'-separated;
// '*' in the last segment stands for any characters of a file name
// ("js/*.js"); '#' starts a comment. A listed path still goes through
// StaticFiles::resolve, so it can never name a file outside the root, a
// dot-file or a special file. A root without a manifest serves nothing.
//
// Versioned assets: in every listed HTML file, an attribute value
// ("...") that names another listed file by its root-relative path gets
// "?v=<content hash>" appended. A request carrying the asset's current
// version may cache it for a year (immutable); any other request of an
// asset, and every HTML file, is sent with no-cache so the browser
// revalidates (304 when unchanged).
#pragma once

#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace efeplan::server {

class StaticAssets {
 public:
  // One representation of a file: its bytes in one content coding.
  struct Body {
    std::shared_ptr<const std::string> bytes;
    const char* coding = nullptr;  // nullptr (identity), "gzip" or "br"
    std::string etag;              // quoted, differs per coding
  };
  struct Asset {
    std::string path;  // relative to the root ("index.html", "js/api.js")
    std::string content_type;
    std::string version;        // content hash (hex), the ?v= value
    std::string last_modified;  // IMF-fixdate (RFC 9110)
    std::time_t mtime = 0;
    bool html = false;
    Body identity;
    std::optional<Body> gzip;    // when smaller than identity
    std::optional<Body> brotli;  // when smaller
  };

  struct Options {
    // Measured on the Plotly bundle (1.5 MB; server/README.md): gzip 9
    // takes ~0.1 s; Brotli 5 ~0.5 s for 454 KB against 11's ~10 s for 410 KB.
    int gzip_level = 9;
    int brotli_quality = 5;
  };

  // Reads and compresses everything the manifest lists (about 0.6 s for
  // the dashboard with its Plotly bundle).
  explicit StaticAssets(const std::filesystem::path& root);
  StaticAssets(const std::filesystem::path& root, Options options);
  StaticAssets(const StaticAssets&) = delete;
  StaticAssets& operator=(const StaticAssets&) = delete;

  // The file for a decoded request path ("/" and "/dir/" name index.html),
  // or nullopt when the manifest does not list it.
  [[nodiscard]] std::optional<Asset> find(std::string_view url_path) const;
  // The representation to send for an Accept-Encoding value: Brotli, then
  // gzip, when the client accepts them (q=0 refuses) and they exist.
  [[nodiscard]] static const Body& choose(const Asset& asset, std::string_view accept_encoding);

  // Paths served (sorted), and what went wrong while loading (one line
  // each: a listed path that matched nothing or was refused).
  [[nodiscard]] std::vector<std::string> paths() const;
  [[nodiscard]] const std::vector<std::string>& problems() const { return problems_; }
 private:
  void load(const std::filesystem::path& root);
  void compress_all();

  Options options_;
  std::vector<std::string> problems_;
  // Written by the constructor only; read by any number of threads after.
  std::map<std::string, Asset, std::less<>> assets_;
};

// Whether an Accept-Encoding value accepts `coding` (a q=0 entry refuses it;
// "*" accepts any coding not named).
bool accepts_encoding(std::string_view accept_encoding, std::string_view coding);

// RFC 9110 IMF-fixdate <-> time_t (UTC); nullopt when `text` is not one.
std::string http_date(std::time_t t);
std::optional<std::time_t> parse_http_date(std::string_view text);

// Compresses with gzip (zlib, `level` 1-9) or Brotli (`quality` 0-11);
// nullopt when the library refuses.
std::optional<std::string> gzip_compress(std::string_view data, int level);
std::optional<std::string> brotli_compress(std::string_view data, int quality);

}  // namespace efeplan::server
