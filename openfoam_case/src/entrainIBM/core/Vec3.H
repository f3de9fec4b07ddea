/*---------------------------------------------------------------------------*\
Description
    A three-component double vector for the plain C++ parts of entrainIBM
    (no OpenFOAM types, so that they can be unit-tested on their own).
    Layout-compatible with Foam::vector (three contiguous doubles).
\*---------------------------------------------------------------------------*/
#ifndef entrain_Vec3_H
#define entrain_Vec3_H

#include <cmath>

namespace entrain
{

struct Vec3
{
    double x, y, z;

    double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
    double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(double s, const Vec3& a) { return {s*a.x, s*a.y, s*a.z}; }
inline Vec3& operator+=(Vec3& a, const Vec3& b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }
inline double dot(const Vec3& a, const Vec3& b) { return a.x*b.x + a.y*b.y + a.z*b.z; }
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline Vec3 cross(const Vec3& a, const Vec3& b)
{
    return {a.y*b.z - a.z*b.y, a.z*b.x - a.x*b.z, a.x*b.y - a.y*b.x};
}

} // namespace entrain

#endif
