; A 3x3 MazeNamo grid (positions p0..p8, row-major; p0 top-left). The robot stands at p6
; facing up; a light box o1 blocks p3 and a heavy box o2 sits on p4; p7 is a wall (no cell).
;   p0 p1 p2
;   p3 p4 p5      o1 on p3 (light), o2 on p4 (heavy)
;   p6 -- p8      robot at p6
; Goal: robot at p0.  Known plan (3 steps, plan.txt): pick o1 up from p3, walk up twice.
(define (problem maze3)
  (:domain mazenamo)
  (:objects r - robot p0 p1 p2 p3 p4 p5 p6 p8 - pos o1 o2 - obstacle)
  (:init
    (rAt r p6) (handempty) (dirIsUp r)
    (oAt o1 p3) (isLight o1) (isMoveable o1) (onGround o1) (clear o1)
    (oAt o2 p4) (isHeavy o2) (isMoveable o2) (onGround o2) (clear o2)
    (posEmpty p0) (posEmpty p1) (posEmpty p2) (posEmpty p5) (posEmpty p8)
    (upTo p0 p3) (upTo p3 p6) (upTo p1 p4) (upTo p2 p5) (upTo p5 p8)
    (downTo p3 p0) (downTo p6 p3) (downTo p4 p1) (downTo p5 p2) (downTo p8 p5)
    (leftTo p0 p1) (leftTo p1 p2) (leftTo p3 p4) (leftTo p4 p5)
    (rightTo p1 p0) (rightTo p2 p1) (rightTo p4 p3) (rightTo p5 p4)
  )
  (:goal (rAt r p0))
)
