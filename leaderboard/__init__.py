"""The leaderboard: every controller on every task, through the one harness."""
