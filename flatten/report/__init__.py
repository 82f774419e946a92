"""The paper's comparison over a sweep, from the trials' results.json (`python -m flatten.report`,
flatten/cli/report.py): results.py reads them back (`LoadedTrial`), stats.py holds the means,
intervals and paired comparisons, table.py the rows, report.csv, paired.csv and report.md,
figures.py the histogram and the coverage curves, write.py writes them all."""
