# The report of an experiment run by kubernetes-experiment.yaml: the shards' parent folder,
# read together (sgim report checks that they are every shard of one experiment, each once).
# Apply it once that Job is complete.
apiVersion: batch/v1
kind: Job
metadata:
  name: sgim-experiment-report
spec:
  template:
    spec:
      restartPolicy: Never
      securityContext: { runAsUser: 1000, runAsGroup: 1000, fsGroup: 1000 }
      containers:
        - name: report
          image: REGISTRY/sgim:latest
          args: ["report", "/results", "--out", "/results/report"]
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: sgim-results }
