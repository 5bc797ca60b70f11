// OctoMap itself, as the peer of lidarcal's octree (bench/setup_octomap.sh builds it).
//
//   octomap_peer insert RAYS RES MAXRANGE REPEATS OUT.bt
//       RAYS: scans as lidarcal writes them (per scan: origin x y z as f64, a u64 count,
//       then x y z as f64 per point, little endian). Inserts every scan with OctoMap's
//       insertPointCloud, REPEATS times into fresh trees, and prints the median time of the
//       first scan's insertion, then the tree's counts; writes the last tree as OUT.bt.
//   octomap_peer count FILE.bt
//       Reads a .bt with OctoMap's reader and prints its counts.
//
// Counts: "nodes N leaves L occupied O occupied_finest F" (F: finest cells under occupied
// leaves, each leaf d levels up counting 8^d).
#include <octomap/octomap.h>
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

using namespace octomap;

struct Scan {
  point3d origin;
  Pointcloud cloud;
};

static std::vector<Scan> read_rays(const char* path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) { std::cerr << "cannot open " << path << "\n"; std::exit(2); }
  std::vector<Scan> scans;
  while (true) {
    double o[3];
    if (!in.read(reinterpret_cast<char*>(o), sizeof o)) break;
    uint64_t n = 0;
    in.read(reinterpret_cast<char*>(&n), sizeof n);
    Scan s;
    s.origin = point3d(o[0], o[1], o[2]);
    s.cloud.reserve(n);
    std::vector<double> xyz(3 * n);
    in.read(reinterpret_cast<char*>(xyz.data()), 3 * n * sizeof(double));
    for (uint64_t i = 0; i < n; ++i) s.cloud.push_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    scans.push_back(std::move(s));
  }
  return scans;
}

static void counts(const OcTree& t) {
  unsigned long long leaves = 0, occ = 0, finest = 0;
  const unsigned depth = t.getTreeDepth();
  for (OcTree::leaf_iterator it = t.begin_leafs(), end = t.end_leafs(); it != end; ++it) {
    ++leaves;
    if (t.isNodeOccupied(*it)) {
      ++occ;
      finest += 1ull << (3 * (depth - it.getDepth()));
    }
  }
  std::printf("nodes %zu leaves %llu occupied %llu occupied_finest %llu\n", t.size(), leaves, occ, finest);
}

int main(int argc, char** argv) {
  if (argc >= 7 && std::string(argv[1]) == "insert") {
    std::vector<Scan> scans = read_rays(argv[2]);
    const double res = std::stod(argv[3]), maxrange = std::stod(argv[4]);
    const int repeats = std::max(1, std::stoi(argv[5]));
    std::vector<double> ms;
    OcTree* last = nullptr;
    for (int r = 0; r < repeats; ++r) {
      delete last;
      last = new OcTree(res);
      auto t0 = std::chrono::steady_clock::now();
      last->insertPointCloud(scans[0].cloud, scans[0].origin, maxrange);
      auto t1 = std::chrono::steady_clock::now();
      ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      for (size_t i = 1; i < scans.size(); ++i) last->insertPointCloud(scans[i].cloud, scans[i].origin, maxrange);
    }
    std::sort(ms.begin(), ms.end());
    std::printf("first_scan_ms %.3f points %zu scans %zu\n", ms[ms.size() / 2], scans[0].cloud.size(), scans.size());
    counts(*last);
    if (!last->writeBinary(argv[6])) { std::cerr << "cannot write " << argv[6] << "\n"; return 2; }
    delete last;
    return 0;
  }
  if (argc == 3 && std::string(argv[1]) == "count") {
    OcTree t(0.1);
    if (!t.readBinary(argv[2])) { std::cerr << "OctoMap cannot read " << argv[2] << "\n"; return 2; }
    std::printf("res %g ", t.getResolution());
    counts(t);
    return 0;
  }
  std::cerr << "usage: octomap_peer insert RAYS RES MAXRANGE REPEATS OUT.bt | count FILE.bt\n";
  return 2;
}
