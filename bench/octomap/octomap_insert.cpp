// OctoMap's half of the occupancy comparison (bench/octomap/compare.sh builds and runs it).
// Reads bench/out/occupancy_cloud.bin (little-endian f64: origin, then N x 3), times
// insertPointCloud (free-space rays, maxrange -1) and, without rays, updateNode per point,
// each on a fresh tree, median of repeats; writes the occupied leaf centres of the ray map
// (f64 x 3 each) for hct to compare, and prints one JSON line.
#include <octomap/octomap.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <vector>

int main(int argc, char** argv) {
    if (argc < 4) {
        std::cerr << "usage: octomap_insert CLOUD RESOLUTION OUT [REPS]\n";
        return 2;
    }
    const double res = std::atof(argv[2]);
    const int reps = argc > 4 ? std::atoi(argv[4]) : 5;
    std::ifstream in(argv[1], std::ios::binary);
    std::vector<double> v;
    double x;
    while (in.read(reinterpret_cast<char*>(&x), sizeof x)) v.push_back(x);
    if (v.size() < 6 || v.size() % 3 != 0) {
        std::cerr << "bad cloud file\n";
        return 2;
    }
    octomap::point3d origin(v[0], v[1], v[2]);
    octomap::Pointcloud cloud;
    for (size_t i = 3; i < v.size(); i += 3) cloud.push_back(v[i], v[i + 1], v[i + 2]);
    using clk = std::chrono::steady_clock;
    auto median = [](std::vector<double> t) {
        std::sort(t.begin(), t.end());
        return t[t.size() / 2];
    };
    std::vector<double> rays, norays;
    size_t leaves = 0;
    for (int r = 0; r < reps; ++r) {
        octomap::OcTree tree(res);
        auto t0 = clk::now();
        tree.insertPointCloud(cloud, origin, -1.0, false, false);
        rays.push_back(std::chrono::duration<double, std::milli>(clk::now() - t0).count());
        if (r == reps - 1) {
            std::ofstream out(argv[3], std::ios::binary);
            for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
                if (!tree.isNodeOccupied(*it)) continue;
                // Leaves may be pruned to bigger cubes: expand them to cells of `res`.
                double size = it.getSize();
                int n = static_cast<int>(size / res + 0.5);
                octomap::point3d c = it.getCoordinate();
                for (int i = 0; i < n; ++i)
                    for (int j = 0; j < n; ++j)
                        for (int k = 0; k < n; ++k) {
                            double p[3] = {c.x() - size / 2 + (i + 0.5) * res,
                                           c.y() - size / 2 + (j + 0.5) * res,
                                           c.z() - size / 2 + (k + 0.5) * res};
                            out.write(reinterpret_cast<const char*>(p), sizeof p);
                            ++leaves;
                        }
            }
        }
    }
    for (int r = 0; r < reps; ++r) {
        octomap::OcTree tree(res);
        auto t0 = clk::now();
        for (const auto& p : cloud) tree.updateNode(p, true, false);
        norays.push_back(std::chrono::duration<double, std::milli>(clk::now() - t0).count());
    }
    std::printf("{\"points\": %zu, \"rays_ms\": %.2f, \"no_rays_ms\": %.2f, \"occupied_cells\": %zu}\n",
                cloud.size(), median(rays), median(norays), leaves);
    return 0;
}
