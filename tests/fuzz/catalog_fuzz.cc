// The shoe catalog (catalog.json) and the glTF shoes it names (render/catalog.h,
// shoe_asset.h) on untrusted bytes: a bad file is an error naming the file, never a crash.
// The first byte picks the loader; the rest is the file.
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <string>

#include "render/catalog.h"
#include "render/shoe_asset.h"

using namespace vton;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const int kind = data[0] % 3;
  static const std::string dir = [] {
    char tmpl[] = "/tmp/vton-fuzz-catalog-XXXXXX";
    const char* d = mkdtemp(tmpl);
    if (!d) std::abort();
    return std::string(d);
  }();
  const std::string path = dir + (kind == 0 ? "/catalog.json" : kind == 1 ? "/shoe.gltf" : "/shoe.glb");
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  }
  if (kind == 0) {
    auto catalog = render::LoadShoeCatalog(path);
    if (!catalog.ok() && catalog.status().message().empty()) std::abort();
  } else {
    auto shoe = render::LoadGltfShoe(path);
    if (!shoe.ok() && shoe.status().message().empty()) std::abort();
  }
  return 0;
}
