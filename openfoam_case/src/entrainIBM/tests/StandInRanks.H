// Stand-in ranks for the unit tests: n "ranks" as threads of one process,
// each with a SphereReduction that passes messages through shared mailboxes
// (exchange) and sums over all of them in rank order (sumAll), as MPI would.
#ifndef entrain_StandInRanks_H
#define entrain_StandInRanks_H

#include "core/SphereReduction.H"

#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

namespace testing
{

class StandInWorld
{
public:
    explicit StandInWorld(int ranks)
    :
        ranks_(ranks), arrived_(0), generation_(0), contributions_(ranks)
    {}

    int ranks() const { return ranks_; }

    void post(int from, int to, const std::vector<double>& data)
    {
        std::lock_guard<std::mutex> lock(mutex_);
        mail_[std::make_pair(from, to)].push_back(data);
        ready_.notify_all();
    }

    std::vector<double> take(int from, int to)
    {
        std::unique_lock<std::mutex> lock(mutex_);
        auto& box = mail_[std::make_pair(from, to)];
        ready_.wait(lock, [&box] { return !box.empty(); });
        std::vector<double> data(std::move(box.front()));
        box.pop_front();
        return data;
    }

    void sum(int rank, std::vector<double>& values)
    {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            contributions_[rank] = values;
        }
        barrier();
        std::vector<double> total(values.size(), 0.0);
        for (int r = 0; r < ranks_; ++r)
        {
            if (contributions_[r].size() != values.size())
            {
                throw std::logic_error("sumAll: ranks passed different lengths");
            }
            for (std::size_t i = 0; i < values.size(); ++i) total[i] += contributions_[r][i];
        }
        barrier();
        values.swap(total);
    }

private:
    void barrier()
    {
        std::unique_lock<std::mutex> lock(mutex_);
        const long generation = generation_;
        if (++arrived_ == ranks_)
        {
            arrived_ = 0;
            ++generation_;
            ready_.notify_all();
        }
        else
        {
            ready_.wait(lock, [this, generation] { return generation_ != generation; });
        }
    }

    int ranks_;
    int arrived_;
    long generation_;
    std::mutex mutex_;
    std::condition_variable ready_;
    std::map<std::pair<int, int>, std::deque<std::vector<double>>> mail_;
    std::vector<std::vector<double>> contributions_;
};


class StandInRank
:
    public entrain::SphereReduction
{
public:
    StandInRank(StandInWorld& world, int rank) : world_(world), rank_(rank), exchanges_(0) {}

    int rank() const { return rank_; }
    int ranks() const { return world_.ranks(); }

    void exchange
    (
        const std::vector<int>& neighbours,
        const std::vector<std::vector<double>>& send,
        std::vector<std::vector<double>>& recv
    )
    {
        for (std::size_t i = 0; i < neighbours.size(); ++i)
        {
            if (neighbours[i] == rank_) throw std::logic_error("exchange with itself");
            world_.post(rank_, neighbours[i], send[i]);
            sentTo_.insert(neighbours[i]);
        }
        for (std::size_t i = 0; i < neighbours.size(); ++i)
        {
            std::vector<double> got = world_.take(neighbours[i], rank_);
            if (got.size() != recv[i].size())
            {
                throw std::logic_error("exchange: a message of unexpected length");
            }
            recv[i].swap(got);
        }
        exchanges_ += neighbours.empty() ? 0 : 1;
    }

    void sumAll(std::vector<double>& values) { world_.sum(rank_, values); }

    //- Exchanges with at least one neighbour so far
    long exchanges() const { return exchanges_; }

    //- The ranks sent to since the last call (and forget them)
    std::set<int> takeSentTo()
    {
        std::set<int> sent;
        sent.swap(sentTo_);
        return sent;
    }

private:
    StandInWorld& world_;
    int rank_;
    long exchanges_;
    std::set<int> sentTo_;
};


//- Run body(rank) on n stand-in ranks, one thread each
inline void runRanks(int n, const std::function<void(StandInRank&)>& body)
{
    StandInWorld world(n);
    std::vector<StandInRank> ranks;
    ranks.reserve(n);
    for (int r = 0; r < n; ++r) ranks.emplace_back(world, r);
    std::vector<std::thread> threads;
    for (int r = 0; r < n; ++r)
    {
        threads.emplace_back([&body, &ranks, r] { body(ranks[r]); });
    }
    for (auto& t : threads) t.join();
}

} // namespace testing

#endif
