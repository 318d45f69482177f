// The dashboard's files, loaded and compressed once (see static_assets.hpp).
#include "efeplan/server/static_assets.hpp"

#include <brotli/encode.h>
#include <fnmatch.h>
#include <sys/stat.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cinttypes>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <utility>

#include "efeplan/server/static_files.hpp"

namespace efeplan::server {

namespace fs = std::filesystem;

namespace {

// FNV-1a, 64 bits: a content hash for validators and version strings (not a
// security boundary: an ETag only has to change when the bytes do).
std::string content_hash(std::string_view data) {
  std::uint64_t h = 1469598103934665603ULL;
  for (const char c : data) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  char buf[20];
  std::snprintf(buf, sizeof buf, "%016" PRIx64, h);
  return buf;
}

std::string trim(std::string s) {
  const auto hash = s.find('#');
  if (hash != std::string::npos) s.erase(hash);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  std::size_t i = 0;
  while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
  return s.substr(i);
}

bool compressible(std::string_view type) {
  return type.rfind("text/", 0) == 0 || type.rfind("image/svg+xml", 0) == 0 ||
         type.rfind("application/json", 0) == 0 || type.rfind("application/wasm", 0) == 0;
}

std::optional<std::string> read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream out;
  out << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return out.str();
}

// `"name"` and `'name'` in an HTML file -> the same with "?v=<version>".
void version_references(std::string& html, const std::string& name, const std::string& version) {
  for (const char quote : {'"', '\''}) {
    const std::string needle = std::string(1, quote) + name + quote;
    const std::string replacement = std::string(1, quote) + name + "?v=" + version + quote;
    std::size_t pos = 0;
    while ((pos = html.find(needle, pos)) != std::string::npos) {
      html.replace(pos, needle.size(), replacement);
      pos += replacement.size();
    }
  }
}

}  // namespace

bool accepts_encoding(std::string_view header, std::string_view coding) {
  bool star = false;
  bool named = false;
  bool accepted = false;
  std::size_t pos = 0;
  while (pos <= header.size()) {
    const std::size_t comma = std::min(header.find(',', pos), header.size());
    std::string_view item = header.substr(pos, comma - pos);
    pos = comma + 1;
    const std::size_t semi = item.find(';');
    std::string_view name = item.substr(0, semi);
    while (!name.empty() && name.front() == ' ') name.remove_prefix(1);
    while (!name.empty() && name.back() == ' ') name.remove_suffix(1);
    bool zero = false;
    if (semi != std::string_view::npos) {
      std::string params(item.substr(semi + 1));
      params.erase(std::remove(params.begin(), params.end(), ' '), params.end());
      if (params.rfind("q=", 0) == 0) {
        const std::string q = params.substr(2);
        zero = !q.empty() && q.find_first_not_of("0.") == std::string::npos;
      }
    }
    const auto same = [](std::string_view a, std::string_view b) {
      return a.size() == b.size() &&
             std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
               return std::tolower(static_cast<unsigned char>(x)) ==
                      std::tolower(static_cast<unsigned char>(y));
             });
    };
    if (same(name, coding)) {
      named = true;
      accepted = !zero;
    } else if (name == "*") {
      star = !zero;
    }
  }
  return named ? accepted : star;
}

std::string http_date(std::time_t t) {
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  return buf;
}

std::optional<std::time_t> parse_http_date(std::string_view text) {
  if (text.size() > 64) return std::nullopt;
  const std::string s(text);
  std::tm tm{};
  const char* end = strptime(s.c_str(), "%a, %d %b %Y %H:%M:%S GMT", &tm);
  if (end == nullptr || *end != '\0') return std::nullopt;
  return timegm(&tm);
}

std::optional<std::string> gzip_compress(std::string_view data, int level) {
  z_stream z{};
  // 15 + 16: a gzip header and trailer around the deflate stream.
  if (deflateInit2(&z, level, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
    return std::nullopt;
  }
  std::string out(deflateBound(&z, static_cast<uLong>(data.size())), '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = static_cast<uInt>(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&z, Z_FINISH);
  const std::size_t n = z.total_out;
  deflateEnd(&z);
  if (rc != Z_STREAM_END) return std::nullopt;
  out.resize(n);
  return out;
}

std::optional<std::string> brotli_compress(std::string_view data, int quality) {
  std::size_t n = BrotliEncoderMaxCompressedSize(data.size());
  if (n == 0) return std::nullopt;
  std::string out(n, '\0');
  if (BrotliEncoderCompress(quality, BROTLI_DEFAULT_WINDOW, BROTLI_MODE_TEXT, data.size(),
                            reinterpret_cast<const uint8_t*>(data.data()), &n,
                            reinterpret_cast<uint8_t*>(out.data())) != BROTLI_TRUE) {
    return std::nullopt;
  }
  out.resize(n);
  return out;
}

StaticAssets::StaticAssets(const fs::path& root) : StaticAssets(root, Options{}) {}

StaticAssets::StaticAssets(const fs::path& root, Options options) : options_(options) {
  load(root);
  compress_all();
}

void StaticAssets::load(const fs::path& root) {
  const StaticFiles files(root);
  if (!files.available()) return;
  const auto manifest = read_all(files.root() / "static-files.txt");
  if (!manifest) {
    problems_.push_back("no static-files.txt in " + files.root().string() + ": no files are served");
    return;
  }
  // The manifest's lines -> relative paths of regular files under the root.
  std::vector<std::string> listed;
  std::istringstream lines(*manifest);
  for (std::string line; std::getline(lines, line);) {
    line = trim(line);
    if (line.empty()) continue;
    const std::size_t slash = line.rfind('/');
    const std::string dir = slash == std::string::npos ? "" : line.substr(0, slash);
    const std::string name = slash == std::string::npos ? line : line.substr(slash + 1);
    if (dir.find('*') != std::string::npos || name.empty()) {
      problems_.push_back("static-files.txt: '" + line + "': '*' only in the file name");
      continue;
    }
    if (name.find('*') == std::string::npos) {
      listed.push_back(line);
      continue;
    }
    // Only names are matched here; every match goes through resolve() below.
    std::error_code ec;
    const fs::path where = dir.empty() ? files.root() : files.root() / dir;
    std::vector<std::string> matches;
    for (fs::directory_iterator it(where, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string file = it->path().filename().string();
      if (fnmatch(name.c_str(), file.c_str(), FNM_PERIOD) == 0) {
        matches.push_back(dir.empty() ? file : dir + "/" + file);
      }
    }
    if (matches.empty()) problems_.push_back("static-files.txt: '" + line + "' matches no file");
    std::sort(matches.begin(), matches.end());
    listed.insert(listed.end(), matches.begin(), matches.end());
  }

  for (const std::string& rel : listed) {
    if (assets_.count(rel) > 0) continue;
    const auto real = files.resolve("/" + rel);
    if (!real) {
      problems_.push_back("static-files.txt: '" + rel + "' is not a file under the web root");
      continue;
    }
    auto bytes = read_all(*real);
    struct stat st {};
    if (!bytes || ::stat(real->c_str(), &st) != 0) {
      problems_.push_back("static-files.txt: '" + rel + "' cannot be read");
      continue;
    }
    Asset a;
    a.path = rel;
    a.content_type = std::string(StaticFiles::content_type(*real));
    a.mtime = st.st_mtime;
    a.last_modified = http_date(st.st_mtime);
    a.html = a.content_type.rfind("text/html", 0) == 0;
    a.identity.bytes = std::make_shared<const std::string>(std::move(*bytes));
    assets_.emplace(rel, std::move(a));
  }

  // Versions: every file's content hash; then the HTML files' references to
  // the other files carry them, and the HTML's own hash is of the result.
  for (auto& [rel, a] : assets_) {
    if (!a.html) a.version = content_hash(*a.identity.bytes);
  }
  for (auto& [rel, a] : assets_) {
    if (!a.html) continue;
    std::string html = *a.identity.bytes;
    for (const auto& [other, b] : assets_) {
      if (!b.html) version_references(html, other, b.version);
    }
    a.identity.bytes = std::make_shared<const std::string>(std::move(html));
    a.version = content_hash(*a.identity.bytes);
  }
  for (auto& [rel, a] : assets_) a.identity.etag = "\"" + a.version + "\"";
}

void StaticAssets::compress_all() {
  for (auto& [rel, a] : assets_) {
    if (!compressible(a.content_type)) continue;
    const std::string& bytes = *a.identity.bytes;
    for (const bool brotli : {false, true}) {
      auto packed = brotli ? brotli_compress(bytes, options_.brotli_quality)
                           : gzip_compress(bytes, options_.gzip_level);
      if (!packed || packed->size() >= bytes.size()) continue;
      Body b;
      b.bytes = std::make_shared<const std::string>(std::move(*packed));
      b.coding = brotli ? "br" : "gzip";
      b.etag = "\"" + a.version + (brotli ? "-br" : "-gz") + "\"";
      (brotli ? a.brotli : a.gzip) = std::move(b);
    }
  }
}

std::optional<StaticAssets::Asset> StaticAssets::find(std::string_view url_path) const {
  if (url_path.empty() || url_path.front() != '/') return std::nullopt;
  std::string rel(url_path.substr(1));
  if (rel.empty() || rel.back() == '/') rel += "index.html";
  const auto it = assets_.find(rel);
  if (it == assets_.end()) return std::nullopt;
  return it->second;
}

const StaticAssets::Body& StaticAssets::choose(const Asset& asset,
                                               std::string_view accept_encoding) {
  if (asset.brotli && accepts_encoding(accept_encoding, "br")) return *asset.brotli;
  if (asset.gzip && accepts_encoding(accept_encoding, "gzip")) return *asset.gzip;
  return asset.identity;
}

std::vector<std::string> StaticAssets::paths() const {
  std::vector<std::string> out;
  for (const auto& [rel, a] : assets_) out.push_back(rel);
  return out;
}

}  // namespace efeplan::server
