#include "DeltaKernel.H"

#include <cmath>
#include <stdexcept>

namespace entrain
{

DeltaKernel::DeltaKernel(Type type)
:
    type_(type)
{}

DeltaKernel DeltaKernel::fromName(const std::string& name)
{
    if (name == "roma3") return DeltaKernel(Type::roma3);
    if (name == "peskin4") return DeltaKernel(Type::peskin4);
    throw std::invalid_argument
    (
        "kernel: got '" + name + "'; accepted: roma3, peskin4"
    );
}

double DeltaKernel::operator()(double r) const
{
    const double a = std::fabs(r);
    if (type_ == Type::roma3)
    {
        if (a <= 0.5)
        {
            return (1.0 + std::sqrt(1.0 - 3.0*a*a))/3.0;
        }
        if (a <= 1.5)
        {
            const double b = 1.0 - a;
            return (5.0 - 3.0*a - std::sqrt(std::fmax(0.0, 1.0 - 3.0*b*b)))/6.0;
        }
        return 0.0;
    }
    // Peskin (2002) 4-point kernel
    if (a <= 1.0)
    {
        return (3.0 - 2.0*a + std::sqrt(1.0 + 4.0*a - 4.0*a*a))/8.0;
    }
    if (a <= 2.0)
    {
        return (5.0 - 2.0*a - std::sqrt(std::fmax(0.0, -7.0 + 12.0*a - 4.0*a*a)))/8.0;
    }
    return 0.0;
}

double DeltaKernel::halfWidth() const
{
    return type_ == Type::roma3 ? 1.5 : 2.0;
}

int DeltaKernel::points() const
{
    return type_ == Type::roma3 ? 3 : 4;
}

std::string DeltaKernel::name() const
{
    return type_ == Type::roma3 ? "roma3" : "peskin4";
}

} // namespace entrain
