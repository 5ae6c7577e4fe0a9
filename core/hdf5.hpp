// A small RAII wrapper over the HDF5 C API: n-dimensional datasets of double, float and
// integer values, and scalar/string attributes. Errors: IoError naming the file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace arteria {

template <class T>
struct H5Array {
  std::vector<std::size_t> shape;  // row-major (C order), as h5py shows it
  std::vector<T> values;
};

class H5File {
 public:
  enum class Mode { Read, Create /* truncates */, ReadWrite };
  H5File(const std::filesystem::path& path, Mode mode);
  ~H5File();
  H5File(H5File&& other) noexcept;
  H5File& operator=(H5File&&) = delete;
  H5File(const H5File&) = delete;

  // `name` may contain '/' groups, which are created as needed.
  void write(const std::string& name, const std::vector<std::size_t>& shape, const double* data);
  void write(const std::string& name, const std::vector<std::size_t>& shape, const float* data);
  void write(const std::string& name, const std::vector<std::size_t>& shape,
             const std::int32_t* data);
  void write(const std::string& name, const std::vector<std::size_t>& shape,
             const std::int64_t* data);
  bool has(const std::string& name) const;
  // Any numeric dataset, converted by HDF5 to the requested type.
  H5Array<double> readDouble(const std::string& name) const;
  H5Array<std::int64_t> readInt(const std::string& name) const;
  // Attributes on the root group (or on dataset `object` if given).
  void setAttribute(const std::string& key, double value, const std::string& object = "/");
  void setAttribute(const std::string& key, const std::string& value,
                    const std::string& object = "/");
  double attributeDouble(const std::string& key, const std::string& object = "/") const;
  std::string attributeString(const std::string& key, const std::string& object = "/") const;

  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  long long id_ = -1;  // hid_t
};

}  // namespace arteria
