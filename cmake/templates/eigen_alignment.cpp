// Prints Eigen's heap and static alignment under the flags gmmx is compiled with (cmake/GmmxInstall.cmake).
#include <cstdio>

#include <Eigen/Core>

int main() { std::printf("%d;%d", EIGEN_MAX_ALIGN_BYTES, EIGEN_MAX_STATIC_ALIGN_BYTES); }
