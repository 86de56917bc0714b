// OctoMap scan graphs (.graph): the binary format of ScanGraph::writeBinary, which OctoMap's
// log2graph writes and graph2tree reads (point clouds in their sensor frames, each with its pose).
//
// Layout (little-endian, as ScanGraph::writeBinary writes it on x86): uint32 node count; per node a
// point cloud (uint32 point count, then per point an int32 and three float64: Vector3::writeBinary),
// its pose (a Vector3 as above, then an int32 and four float64: the quaternion w, x, y, z) and a
// uint32 id; then uint32 edge count; per edge two uint32 node ids, a pose and a float64 weight.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <octomap/Pointcloud.h>
#include <octomap/octomap_types.h>

namespace surfront {

// One scan as graph2tree inserts it: the cloud transformed by its node's pose, and the sensor origin
// (the pose's translation, passed through the same transforms graph2tree applies).
struct GraphScan {
  octomap::Pointcloud cloud;
  octomap::point3d origin;
  unsigned int id = 0;  // the node's id
};

// What a graph holds.
struct ScanGraphInfo {
  std::size_t nodes = 0;
  std::size_t edges = 0;
  std::size_t points = 0;
};

// Parses a scan graph as OctoMap's ScanGraph::readBinary reads it (each float64 narrowed to float)
// and transforms each node exactly as graph2tree does (the cloud by its pose, Pointcloud::transform;
// the origin as pose.transform(pose.inv().transform(pose.trans()))). Unlike OctoMap's reader, which
// reserves what the counts say and reads on past a truncation, it checks first that every count fits
// the bytes that follow, and requires every point and pose to be finite, every rotation a unit
// quaternion (within 1e-2), every node to have points, edges to name nodes of the graph, and nothing
// to follow the last edge. Throws IoError naming `path`, the first problem (the scan or edge) and
// its byte offset.
[[nodiscard]] std::vector<GraphScan> parseScanGraph(std::string_view bytes, const std::string& path,
                                                    ScanGraphInfo* info = nullptr);

// Reads the file (readFile) and parses it (parseScanGraph); IoError naming `path` either way.
[[nodiscard]] std::vector<GraphScan> readScanGraph(const std::string& path, ScanGraphInfo* info = nullptr);

// A scan to write: the cloud in the sensor's frame and the sensor's pose in the world.
struct SensorScan {
  octomap::Pointcloud cloud;
  octomap::pose6d pose;
};

// The scans as a graph, the bytes OctoMap's ScanGraph::writeBinary writes for a graph of them made
// with addNode (ids 0, 1, ...) and, between each node and the next, addEdge with their relative pose
// (weight 1).
[[nodiscard]] std::string encodeScanGraph(const std::vector<SensorScan>& scans);
// Writes encodeScanGraph atomically. IoError naming the path when it cannot.
void writeScanGraph(const std::vector<SensorScan>& scans, const std::string& path);

}  // namespace surfront
