// The formulas written in both languages, against the example values of tests/data/formulas.csv (the Python
// side reads the same rows in tests/test_formulas.py)
#include "testing.H"
#include "core/DeltaKernel.H"
#include "core/SphereMarkers.H"

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace entrain;

static std::vector<std::vector<std::string>> formulaRows(const std::string& kind)
{
    std::ifstream f(testing::dataDir + "/../formulas.csv");
    std::vector<std::vector<std::string>> rows;
    std::string line;
    while (std::getline(f, line))
    {
        if (line.empty() || line[0] == '#') continue;
        std::vector<std::string> cells;
        std::stringstream s(line);
        std::string cell;
        while (std::getline(s, cell, ',')) cells.push_back(cell);
        if (!cells.empty() && cells[0] == kind) rows.push_back(cells);
    }
    return rows;
}

TEST(formulas_marker_count_as_the_python_side)
{
    const auto rows = formulaRows("markers");
    CHECK(rows.size() >= 6);
    for (const auto& row : rows)
    {
        CHECK(row.size() == 5);
        CHECK(SphereMarkers::count(std::stod(row[1]), std::stod(row[2]), std::stod(row[3])) == std::stoi(row[4]));
    }
}

TEST(formulas_kernel_half_width_as_the_python_side)
{
    const auto rows = formulaRows("kernel");
    CHECK(rows.size() == 2);
    for (const auto& row : rows)
    {
        CHECK(row.size() == 3);
        CHECK(DeltaKernel::fromName(row[1]).halfWidth() == std::stod(row[2]));
    }
}
