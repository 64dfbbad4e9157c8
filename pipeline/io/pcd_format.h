#pragma once
// PCD v0.7 point clouds (ascii, binary, binary_compressed): the reader validates the header against
// the data before it reads a value (rows with a non-finite coordinate are no-returns, dropped and
// counted); the writer stores whatever it is given. Used through pipeline/io/point_cloud_io.h.

#include <string>

#include "pipeline/io/point_cloud_io.h"

namespace gmmx::io {

/// Parses a PCD file held in memory; `file` labels the FormatError messages.
PointCloud read_pcd(const std::string& data, const std::string& file);
/// The bytes of a PCD file of the cloud in the given DATA encoding.
std::string write_pcd(const PointCloud& cloud, PcdEncoding enc);

}  // namespace gmmx::io
